"""The dispatcher's one send, against raw sockets on loopback: it reads no more of a receiver's answer than
the delivery log keeps, follows no redirect and never connects to an address that is not allowed."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from app.config import Settings
from app.webhooks import dispatcher as dispatcher_module
from app.webhooks.dispatcher import ANSWER_BYTES, Dispatcher


class RawServer:
    """Accepts connections on 127.0.0.1, sends `head` and then `chunk` until the client goes (or 20 s pass)."""

    def __init__(self, head: bytes, chunk: bytes = b"") -> None:
        self.head, self.chunk, self.connections = head, chunk, 0
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.connections += 1
            with conn:
                conn.settimeout(5)
                try:
                    conn.recv(65536)
                    conn.sendall(self.head)
                    deadline = time.monotonic() + 20
                    while self.chunk and time.monotonic() < deadline:
                        conn.sendall(self.chunk)
                except OSError:
                    pass

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def sender(tmp_path):
    d = Dispatcher(None, Settings(data_dir=tmp_path, webhook_allow_networks=["127.0.0.0/8"], webhook_timeout_s=5))
    yield d
    d._http.close()


def test_an_endless_answer_is_cut_after_what_the_log_keeps(sender):
    chunk = b"1000\r\n" + b"x" * 4096 + b"\r\n"
    server = RawServer(b"HTTP/1.1 500 Busy\r\nTransfer-Encoding: chunked\r\n\r\n", chunk)
    try:
        started = time.monotonic()
        status, error = sender.send(f"http://127.0.0.1:{server.port}/hooks", b"{}", {})
        took = time.monotonic() - started
    finally:
        server.close()
    assert status == 500 and took < 4, took
    assert error.startswith("the receiver answered 500: xxx") and len(error) <= ANSWER_BYTES + 40


def test_a_redirect_is_an_answer_not_followed(sender):
    server = RawServer(b"HTTP/1.1 307 Elsewhere\r\nLocation: http://169.254.169.254/latest/meta-data/\r\n"
                       b"Content-Length: 0\r\n\r\n")
    try:
        status, error = sender.send(f"http://127.0.0.1:{server.port}/hooks", b"{}", {})
    finally:
        server.close()
    assert status == 307 and error == "the receiver answered 307:" and server.connections == 1


def test_no_connection_is_made_to_an_address_that_is_not_allowed(sender, monkeypatch):
    def no_connect(*args, **kwargs):
        raise AssertionError("connected")

    monkeypatch.setattr(dispatcher_module.httpx.Client, "stream", no_connect)
    for url, named in (("https://169.254.169.254/latest/meta-data/", "cloud metadata"),
                       ("https://10.0.0.8/hooks", "private"), ("http://[::1]:8080/hooks", "loopback")):
        status, error = sender.send(url, b"{}", {})
        assert status is None and error.startswith("ReceiverNotAllowed") and named in error, (url, error)
