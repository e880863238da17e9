"""Webhook subscriptions and deliveries: register, list, delete; claim due deliveries and record each
attempt (the delivery log) with exponential backoff between attempts; forget the log past its retention.

A claim is atomic (SQLite: one UPDATE … RETURNING in an immediate transaction; PostgreSQL: FOR UPDATE
SKIP LOCKED) and leases the delivery under a token, so two API processes never send the same attempt; a
process that dies mid-attempt loses nothing: the lease expires and the next claim is the next attempt."""

from __future__ import annotations

import ipaddress
import re
import secrets
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from urllib.parse import urlsplit

import httpx
from sqlalchemy import and_, delete as sql_delete, exists, func, or_, select, update

from app.db.engine import Database
from app.db.models import WebhookAttempt, WebhookDelivery, WebhookEvent, WebhookSubscription, utcnow
from app.errors import IrmkgError
from app.jobs.service import as_utc
from app.webhooks import signing, vault
from app.webhooks.outbox import EVENTS, body_of


class WebhookNotFound(IrmkgError):
    code = "webhook_not_found"


class InvalidWebhook(IrmkgError):
    code = "invalid_webhook"


def _now(now: datetime | None) -> datetime:
    return utcnow() if now is None else as_utc(now)


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ------------------------------------------------------------------------------------------ receivers' addresses
# A receiver may be on a public address, or in a network the operator lists in IRMKG_WEBHOOK_ALLOW_NETWORKS
# (the MES subnet; 127.0.0.0/8 for a receiver on the same host). Everything else — loopback, private, link-local
# (the cloud metadata endpoint 169.254.169.254 among them), shared, multicast, reserved, unspecified — is refused,
# at registration and again on every attempt, against the addresses the host name resolves to then (DNS may
# change); the attempt connects to the address that was checked.

class ReceiverNotAllowed(Exception):
    """The receiver's host is (or resolves to) an address webhooks may not be sent to."""


def networks_of(allowed: Sequence[str]) -> tuple:
    """IRMKG_WEBHOOK_ALLOW_NETWORKS parsed (ValueError naming the bad entry)."""
    found = []
    for entry in allowed:
        try:
            found.append(ipaddress.ip_network(entry, strict=False))
        except ValueError as exc:
            raise ValueError(f"IRMKG_WEBHOOK_ALLOW_NETWORKS: {entry!r} is not a network (CIDR): {exc}") from None
    return tuple(found)


def _kind(ip) -> str | None:
    """What makes `ip` a non-public address (None: a public one)."""
    for kind, flag in (("loopback", ip.is_loopback), ("link-local", ip.is_link_local), ("unspecified", ip.is_unspecified),
                       ("multicast", ip.is_multicast), ("reserved", ip.is_reserved),
                       ("site-local", ip.version == 6 and ip.is_site_local), ("private", ip.is_private)):
        if flag:
            return kind
    return None if ip.is_global else "non-public"


def address_problem(address: str, allowed: Sequence[str]) -> str | None:
    """Why webhooks may not go to `address` (an IP address), or None if they may."""
    ip = ipaddress.ip_address(address.split("%", 1)[0])  # an IPv6 scope (fe80::1%eth0) does not matter here
    if ip.version == 6 and ip.ipv4_mapped is not None:  # ::ffff:169.254.169.254 is 169.254.169.254
        ip = ip.ipv4_mapped
    if any(ip in network for network in networks_of(allowed)):
        return None
    kind = _kind(ip)
    if kind is None:
        return None
    extra = " (the cloud metadata address)" if str(ip) == "169.254.169.254" else ""
    return (f"{ip} is a {kind} address{extra}; receivers must be on a public address or in a network listed in "
            "IRMKG_WEBHOOK_ALLOW_NETWORKS")


def resolve(host: str, port: int) -> list[str]:
    """The addresses `host` resolves to (an IP address: itself). socket.gaierror if it does not resolve."""
    if host == "localhost" or host.endswith(".localhost"):  # always loopback (RFC 6761), whatever a resolver says
        return ["127.0.0.1", "::1"]
    try:
        return [str(ipaddress.ip_address(host))]
    except ValueError:
        pass
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    return list(dict.fromkeys(info[4][0] for info in infos))


def checked_addresses(host: str, port: int, allowed: Sequence[str]) -> list[str]:
    """The addresses of `host`, all of them allowed; ReceiverNotAllowed (or socket.gaierror) otherwise."""
    addresses = resolve(host, port)
    for address in addresses:
        problem = address_problem(address, allowed)
        if problem:
            raise ReceiverNotAllowed(f"the host {host!r} is {address}: {problem}" if address != host else problem)
    if not addresses:
        raise socket.gaierror(f"{host} has no address")
    return addresses


LABEL = re.compile(r"(?!-)[a-z0-9_-]{1,63}(?<!-)")  # underscores: what internal DNS names (compose services) use


def _host_problem(host: str) -> str | None:
    """Why `host` (as urlsplit gives it: lower case, IPv6 without brackets) is no host name or IP address."""
    try:
        ipaddress.ip_address(host)
        return None
    except ValueError:
        pass
    try:
        ascii_host = host.encode("idna").decode("ascii")
    except UnicodeError:
        return f"the host {host!r} is not a valid host name"
    labels = ascii_host.rstrip(".").split(".")
    if len(ascii_host) > 253 or not all(LABEL.fullmatch(label) for label in labels):
        return f"the host {host!r} is not a valid host name (letters, digits, hyphens and underscores between dots)"
    return None


def check_url(url: str, *, allow_http: bool, allow_networks: Sequence[str] = ()) -> None:
    """Refuse a URL the dispatcher could not or may not send to, naming why: http(s) only, a valid host and
    port, no whitespace or control characters; plain http only to loopback unless allowed; a host that is (or
    now resolves to) no public address unless in `allow_networks` (a name that does not resolve yet is taken:
    every attempt checks again)."""
    def refuse(problem: str):
        return InvalidWebhook(f"the webhook URL is not usable: {problem}", details=[f"url: {problem}"])

    if any(c.isspace() or not c.isprintable() for c in url):
        raise refuse("it contains whitespace or control characters (percent-encode them)")
    try:
        parts = urlsplit(url)
    except ValueError as exc:  # e.g. a bracketed host that is no IPv6 address
        raise refuse(str(exc)) from None
    if parts.scheme not in ("https", "http") or not parts.netloc:
        raise InvalidWebhook("the webhook URL must be an absolute https:// URL", details=[f"url: {url!r}"])
    if not parts.hostname:
        raise refuse("it has no host")
    try:
        port = parts.port  # urlsplit checks the port only when asked
    except ValueError:
        port = 0
    if port == 0:
        raise refuse(f"the port in {parts.netloc!r} is not a number from 1 to 65535")
    problem = _host_problem(parts.hostname)
    if problem:
        raise refuse(problem)
    try:
        httpx.URL(url)  # the sender's own parser must take it too
    except httpx.InvalidURL as exc:
        raise refuse(str(exc)) from None
    if parts.scheme == "http" and not (allow_http or _loopback(parts.hostname)):
        raise InvalidWebhook("plain http:// is accepted only for loopback receivers (or with IRMKG_WEBHOOK_ALLOW_HTTP)",
                             details=[f"url: {url!r}"])
    try:
        checked_addresses(parts.hostname, port or (443 if parts.scheme == "https" else 80), allow_networks)
    except ReceiverNotAllowed as exc:
        raise refuse(str(exc)) from None
    except (OSError, UnicodeError):  # does not resolve (yet): each attempt resolves and checks again
        pass


def create(db: Database, url: str, events: Sequence[str], description: str = "", *, allow_http: bool = False,
           allow_networks: Sequence[str] = (), server_secret: bytes | None = None) -> WebhookSubscription:
    """Register a receiver; the returned row carries the signing secret (shown to the caller once). With
    `server_secret` the database keeps the secret sealed under it (app.webhooks.vault)."""
    check_url(url, allow_http=allow_http, allow_networks=allow_networks)
    unknown = [e for e in events if e not in EVENTS]
    if unknown or not events:
        raise InvalidWebhook("unknown or no event types", details=[f"events: {e!r} is not one of {', '.join(EVENTS)}"
                                                                   for e in unknown] or ["events: give at least one"])
    secret = signing.new_secret()
    row = WebhookSubscription(url=url, events=list(dict.fromkeys(events)), description=description,
                              secret=vault.seal(server_secret, secret) if server_secret else secret, created_at=utcnow())
    with db.write() as session:
        session.add(row)
    row.secret = secret  # the detached row the caller gets: the secret itself, for its one answer
    return row


def get(db: Database, subscription_id: int) -> WebhookSubscription:
    with db.read() as session:
        row = session.get(WebhookSubscription, subscription_id)
        if row is None or row.deleted_at is not None:
            raise WebhookNotFound(f"webhook {subscription_id} does not exist")
        return row


def list_all(db: Database, *, offset: int = 0, limit: int = 50) -> tuple[list[WebhookSubscription], int]:
    live = WebhookSubscription.deleted_at.is_(None)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(WebhookSubscription).where(live)) or 0
        rows = session.scalars(select(WebhookSubscription).where(live).order_by(WebhookSubscription.id.desc())
                               .offset(offset).limit(limit)).all()
        return list(rows), total


def delete(db: Database, subscription_id: int) -> None:
    """Stop sending to it: deliveries not yet made are cancelled; its delivery log stays readable."""
    now = utcnow()
    with db.write() as session:
        row = session.get(WebhookSubscription, subscription_id)
        if row is None or row.deleted_at is not None:
            raise WebhookNotFound(f"webhook {subscription_id} does not exist")
        row.deleted_at = now
        session.execute(update(WebhookDelivery).where(WebhookDelivery.subscription_id == subscription_id,
                                                      WebhookDelivery.state.in_(("pending", "sending")))
                        .values(state="cancelled", finished_at=now, claim_token=None, next_attempt_at=None)
                        .execution_options(synchronize_session=False))


def deliveries(db: Database, subscription_id: int, *, state: str | None = None, offset: int = 0,
               limit: int = 50) -> tuple[list[WebhookDelivery], int]:
    """A subscription's deliveries newest first, each with its attempts."""
    get(db, subscription_id)
    where = [WebhookDelivery.subscription_id == subscription_id] + ([WebhookDelivery.state == state] if state else [])
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(WebhookDelivery).where(*where)) or 0
        rows = session.scalars(select(WebhookDelivery).where(*where).order_by(WebhookDelivery.id.desc())
                               .offset(offset).limit(limit)).all()
        return list(rows), total


# ------------------------------------------------------------------------------------------ dispatching

@dataclass(frozen=True)
class Claimed:
    """One attempt to make: where, with which secret, what to send."""

    delivery_id: int
    token: str
    attempt: int
    url: str
    secret: str  # as stored: sealed (app.webhooks.vault) or, for rows older than sealing, the secret itself
    msg_id: str
    event_type: str
    body: bytes


def _due(now: datetime, max_attempts: int):
    return or_(and_(WebhookDelivery.state == "pending", WebhookDelivery.next_attempt_at <= now),
               and_(WebhookDelivery.state == "sending", WebhookDelivery.lease_expires_at < now,
                    WebhookDelivery.attempts < max_attempts))


def any_due(db: Database, *, max_attempts: int, now: datetime | None = None) -> bool:
    """A cheap read, so an idle dispatcher does not take the write lock every poll."""
    now = _now(now)
    with db.read() as session:
        return session.scalar(select(WebhookDelivery.id).where(_due(now, max_attempts)).limit(1)) is not None


def claim_due(db: Database, *, limit: int, lease_s: float, max_attempts: int, now: datetime | None = None) -> list[Claimed]:
    """Lease up to `limit` due deliveries (oldest due first) for one attempt each."""
    now = _now(now)
    token = secrets.token_urlsafe(24)
    values = {"state": "sending", "claim_token": token, "lease_expires_at": now + timedelta(seconds=lease_s),
              "attempts": WebhookDelivery.attempts + 1}
    plain = {"synchronize_session": False}
    due = select(WebhookDelivery.id).where(_due(now, max_attempts)).order_by(WebhookDelivery.next_attempt_at,
                                                                              WebhookDelivery.id).limit(limit)
    with db.write() as session:
        # An attempt whose process died after the last allowed attempt was claimed: give up on it.
        session.execute(update(WebhookDelivery).where(
            WebhookDelivery.state == "sending", WebhookDelivery.lease_expires_at < now,
            WebhookDelivery.attempts >= max_attempts).values(
            state="failed", finished_at=now, claim_token=None, last_error="the last attempt's sender stopped").execution_options(**plain))
        if db.engine.dialect.name == "sqlite":
            ids = session.execute(update(WebhookDelivery).where(WebhookDelivery.id.in_(due))
                                  .values(**values).returning(WebhookDelivery.id).execution_options(**plain)).scalars().all()
        else:
            ids = session.scalars(due.with_for_update(skip_locked=True)).all()
            if ids:
                session.execute(update(WebhookDelivery).where(WebhookDelivery.id.in_(ids)).values(**values)
                                .execution_options(**plain))
        if not ids:
            return []
        rows = session.execute(
            select(WebhookDelivery.id, WebhookDelivery.attempts, WebhookSubscription.url, WebhookSubscription.secret,
                   WebhookEvent).join(WebhookSubscription, WebhookDelivery.subscription_id == WebhookSubscription.id)
            .join(WebhookEvent, WebhookDelivery.event_id == WebhookEvent.id).where(WebhookDelivery.id.in_(ids))
            .order_by(WebhookDelivery.id)).all()
    return [Claimed(r[0], token, r[1], r[2], r[3], r[4].msg_id, r[4].type, body_of(r[4])) for r in rows]


def backoff_s(attempt: int, schedule: Sequence[float]) -> float:
    """The wait after failed attempt number `attempt` (1 = the first): the schedule's entry, the last repeating."""
    return float(schedule[min(attempt, len(schedule)) - 1]) if schedule else 0.0


def record_attempt(db: Database, claimed: Claimed, *, status_code: int | None, error: str | None, started_at: datetime,
                   finished_at: datetime, schedule: Sequence[float], max_attempts: int) -> WebhookAttempt:
    """Log the attempt; the delivery succeeds (2xx), waits for its next attempt, or fails after the last.
    A sender whose lease was taken over meanwhile only logs (its delivery belongs to the new claimer)."""
    ok = status_code is not None and 200 <= status_code < 300
    retry_at = None if ok or claimed.attempt >= max_attempts else \
        as_utc(finished_at) + timedelta(seconds=backoff_s(claimed.attempt, schedule))
    attempt = WebhookAttempt(delivery_id=claimed.delivery_id, attempt=claimed.attempt, status_code=status_code,
                             error=error, started_at=started_at, finished_at=finished_at, next_attempt_at=retry_at)
    state = "succeeded" if ok else ("pending" if retry_at else "failed")
    with db.write() as session:
        session.add(attempt)
        session.execute(update(WebhookDelivery).where(WebhookDelivery.id == claimed.delivery_id,
                                                      WebhookDelivery.claim_token == claimed.token,
                                                      WebhookDelivery.state == "sending").values(
            state=state, claim_token=None, lease_expires_at=None, next_attempt_at=retry_at, last_status_code=status_code,
            last_error=error, finished_at=None if retry_at else finished_at).execution_options(synchronize_session=False))
    return attempt


ENDED = ("succeeded", "failed", "cancelled")
PRUNE_BATCH = 500  # deliveries forgotten per transaction: a backlog of months never holds the write lock long


@dataclass(frozen=True)
class Pruned:
    deliveries: int
    attempts: int
    events: int


def prune(db: Database, *, retention_days: float, now: datetime | None = None, batch: int = PRUNE_BATCH) -> Pruned:
    """Forget the delivery log older than the retention: the deliveries that ended (succeeded, failed or
    cancelled) more than `retention_days` ago, their attempts, and the events none of whose deliveries are
    left. A delivery still pending or being sent stays, however old. In transactions of `batch` deliveries."""
    cutoff = _now(now) - timedelta(days=retention_days)
    plain = {"synchronize_session": False}
    done = [0, 0, 0]
    while True:
        with db.write() as session:
            rows = session.execute(select(WebhookDelivery.id, WebhookDelivery.event_id).where(
                WebhookDelivery.state.in_(ENDED), WebhookDelivery.finished_at < cutoff)
                .order_by(WebhookDelivery.id).limit(batch)).all()
            if not rows:
                return Pruned(*done)
            ids, event_ids = [r[0] for r in rows], {r[1] for r in rows}
            done[1] += session.execute(sql_delete(WebhookAttempt).where(WebhookAttempt.delivery_id.in_(ids))
                                       .execution_options(**plain)).rowcount
            done[0] += session.execute(sql_delete(WebhookDelivery).where(WebhookDelivery.id.in_(ids))
                                       .execution_options(**plain)).rowcount
            done[2] += session.execute(sql_delete(WebhookEvent).where(
                WebhookEvent.id.in_(event_ids), ~exists().where(WebhookDelivery.event_id == WebhookEvent.id))
                .execution_options(**plain)).rowcount


def counts(db: Database) -> dict[str, int]:
    """Deliveries in each state (for /metrics)."""
    with db.read() as session:
        found = dict(session.execute(select(WebhookDelivery.state, func.count()).group_by(WebhookDelivery.state)).all())
    return {s: found.get(s, 0) for s in ("pending", "sending", "succeeded", "failed", "cancelled")}
