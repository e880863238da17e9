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
    """Accepts connections on 127.0.0.1, sends `head` (a byte every `drip_s` seconds if given) and then `chunk`
    until the client goes (or 20 s pass)."""

    def __init__(self, head: bytes, chunk: bytes = b"", drip_s: float = 0.0) -> None:
        self.head, self.chunk, self.drip_s, self.connections = head, chunk, drip_s, 0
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
                    deadline = time.monotonic() + 20
                    if self.drip_s:
                        for byte in self.head:
                            if time.monotonic() > deadline:
                                break
                            conn.sendall(bytes([byte]))
                            time.sleep(self.drip_s)
                    else:
                        conn.sendall(self.head)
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


def test_a_receiver_dripping_its_answer_is_given_up_on_after_the_timeout_in_all(tmp_path):
    sender = Dispatcher(None, Settings(data_dir=tmp_path, webhook_allow_networks=["127.0.0.0/8"], webhook_timeout_s=1.5))
    server = RawServer(b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n", drip_s=0.3)  # each read well within 1.5 s
    try:
        started = time.monotonic()
        status, error = sender.send_within(f"http://127.0.0.1:{server.port}/hooks", b"{}", {})
        took = time.monotonic() - started
    finally:
        server.close()
        sender._http.close()
    assert status is None and error.startswith("Timeout: no complete answer within 1.5 s"), error
    assert 1.4 < took < 3, took  # the whole answer would have taken 12 s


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


def test_over_https_the_checked_address_is_dialled_and_tls_still_checks_the_host_name(sender, tmp_path, monkeypatch):
    import shutil
    import ssl
    import subprocess
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    import httpx

    from app.webhooks import service

    if not shutil.which("openssl"):
        pytest.skip("needs the openssl command to make a certificate")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "1", "-subj", "/CN=receiver.test", "-addext", "subjectAltName=DNS:receiver.test"],
                   check=True, capture_output=True, timeout=60)
    hosts, names = [], []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):  # noqa: N802 - http.server's naming
            self.rfile.read(int(self.headers.get("content-length", 0)))
            hosts.append(self.headers.get("host"))
            self.send_response(200)
            self.send_header("content-length", "0")
            self.end_headers()

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    context.load_cert_chain(cert, key)
    context.sni_callback = lambda sock, name, ctx: names.append(name)
    server.socket = context.wrap_socket(server.socket, server_side=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    port = server.server_address[1]
    monkeypatch.setattr(service, "resolve", lambda host, port: ["127.0.0.1"])  # both names "resolve" to the server
    sender._http.close()
    sender._http = httpx.Client(verify=ssl.create_default_context(cafile=str(cert)), timeout=5, follow_redirects=False)
    try:
        assert sender.send(f"https://receiver.test:{port}/hooks", b"{}", {}) == (200, None)
        status, error = sender.send(f"https://impostor.test:{port}/hooks", b"{}", {})
    finally:
        server.shutdown()
        server.server_close()
    assert names == ["receiver.test", "impostor.test"] and hosts == [f"receiver.test:{port}"]
    assert status is None and "impostor.test" in error and "CERTIFICATE_VERIFY_FAILED" in error
