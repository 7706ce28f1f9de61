"""Web security of the app: trusted hosts, same-origin writes, security headers, rate limits,
and which client a request comes from.

:class:`WebSecurity` is one ASGI middleware doing three checks on every request:

- the ``Host`` header must name a host the server answers to (the bound host,
  ``localhost``, ``127.0.0.1``, ``::1``, and any ``--allowed-host``), which
  closes DNS rebinding: a page on another name that resolves to 127.0.0.1
  cannot talk to the app;
- a state-changing request (any method but GET, HEAD and OPTIONS) that says
  where it comes from (``Origin``, else ``Referer``, else ``Sec-Fetch-Site``)
  must come from the app's own origin: the same scheme, host and port (as
  Django compares them; a missing port is the scheme's default). Browsers send
  ``Origin`` on every cross-origin POST, so a form or script on another site,
  on another port of the same machine (which ``SameSite`` cookies count as
  the same site) or over another scheme, is refused, as is an empty or
  ``null`` ``Origin``; scripts that send none of these headers are not
  browsers and carry no ambient cookie authority;
- every response carries a Content-Security-Policy for the app's own origin,
  ``X-Content-Type-Options: nosniff`` and ``Referrer-Policy``.

A session (and a study's participant) is opened by an unguessable token
(:func:`new_token`) of which the store keeps only the hash (:func:`token_hash`).

:class:`RateLimits` counts attempts per client in the store, so every worker
process on the database sees the same counts. The client is the address the
connection comes from (:func:`client_address`). ``X-Forwarded-For`` and
``X-Forwarded-Proto`` are believed only from the reverse proxies named by
``trusted_proxies`` (``dempref serve --trusted-proxy ADDR``; none by default):
the app (:func:`~dempref.app.server.create_app`) is wrapped in uvicorn's
proxy-headers middleware for exactly those addresses, and ``dempref serve``
turns off uvicorn's own, which would believe them from 127.0.0.1. Anyone else who sends
the headers (to rotate through made-up addresses past a rate limit) is
counted under the address they connect from.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import secrets
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any
from urllib.parse import urlsplit

from dempref.app.errors import AppError, Forbidden
from dempref.app.store import Store
from dempref.errors import InputError

DEFAULT_HOSTS = ("localhost", "127.0.0.1", "::1")
"""Hosts always served, besides the bound one."""

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; style-src-attr 'unsafe-inline'; "
    "img-src 'self' data: blob:; media-src 'self' blob:; connect-src 'self'; "
    "object-src 'none'; base-uri 'self'; form-action 'self'; frame-ancestors 'none'"
)
"""The app's policy: everything from its own origin (inline ``style`` attributes only,
which the front end sets for progress bars)."""

DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; img-src 'self' data: https:; "
    "connect-src 'self'; object-src 'none'; frame-ancestors 'none'"
)
"""The interactive API docs (``/docs``, ``/redoc``) load their scripts from a CDN."""

SECURITY_HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"same-origin"),
    (b"x-frame-options", b"DENY"),
]


DEFAULT_PORTS = {"http": 80, "https": 443}


def host_name(value: str) -> str:
    """The host of a ``Host`` header or a URL's netloc, lower case, without port or brackets."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1 : value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def host_port(value: str) -> int | None:
    """The port of a ``Host`` header (``None`` if it names none, or an unreadable one)."""
    value = value.strip()
    tail = value[value.find("]") + 1 :] if value.startswith("[") else value
    if tail.count(":") != 1:
        return None
    text = tail.rsplit(":", 1)[1]
    return int(text) if text.isdigit() and int(text) <= 65535 else None


def origin_of(url: str) -> tuple[str, str, int] | None:
    """``(scheme, host, port)`` of a URL (the port the scheme's default if none is given),
    or ``None`` if it has no scheme and host or an invalid port."""
    try:
        parts = urlsplit(url.strip())
        port = parts.port
    except ValueError:
        return None
    scheme, host = parts.scheme.lower(), (parts.hostname or "").lower()
    if not scheme or not host:
        return None
    port = port if port is not None else DEFAULT_PORTS.get(scheme)
    return None if port is None else (scheme, host, port)


def client_address(request: Any) -> str:
    """The address a request comes from: the connection's peer, or, behind a trusted
    proxy, the client that proxy names in ``X-Forwarded-For``."""
    client = getattr(request, "client", None)
    return client.host if client and client.host else ""


def check_trusted_proxies(proxies: Iterable[str]) -> tuple[str, ...]:
    """The trusted proxy addresses, each checked to be an IP address or network.

    Raises:
        InputError: an entry is neither (a host name would be a guess; ``*`` trusts
            anyone to name their own address).
    """
    checked = []
    for proxy in proxies:
        text = str(proxy).strip()
        try:
            ipaddress.ip_network(text, strict=False)
        except ValueError:
            raise InputError(
                f"--trusted-proxy {text!r} is not an IP address or network; name the reverse "
                "proxy by its address as this server sees it, e.g. 127.0.0.1 or 10.0.0.0/8."
            ) from None
        checked.append(text)
    return tuple(checked)


class WebSecurity:
    """ASGI middleware: trusted ``Host``, same-origin state changes, security headers.

    Args:
        app: the wrapped ASGI app.
        allowed_hosts: host names served besides :data:`DEFAULT_HOSTS`.
    """

    def __init__(self, app: Any, allowed_hosts: Iterable[str] = ()) -> None:
        self.app = app
        self.hosts = frozenset(host_name(h) for h in (*DEFAULT_HOSTS, *allowed_hosts) if h)

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        refusal = self._refusal(scope, headers)
        if refusal is not None:
            status, message = refusal
            await _send_json(send, status, message)
            return
        policy = DOCS_CSP if scope["path"] in ("/docs", "/redoc") else CSP

        async def with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                message = dict(message)
                message["headers"] = [
                    *message.get("headers", []),
                    *SECURITY_HEADERS,
                    (b"content-security-policy", policy.encode()),
                ]
            await send(message)

        await self.app(scope, receive, with_headers)

    def _refusal(self, scope: dict, headers: dict[str, str]) -> tuple[int, str] | None:
        host = headers.get("host", "")
        if host_name(host) not in self.hosts:
            return 400, (
                f"this server does not answer to the host {host!r}; it answers to "
                f"{', '.join(sorted(self.hosts))}. Start it with `--allowed-host "
                f"{host_name(host) or 'NAME'}` to add one."
            )
        if scope["method"] in SAFE_METHODS:
            return None
        source = headers["origin"] if "origin" in headers else headers.get("referer")
        if source is not None:
            scheme = str(scope.get("scheme") or "http").lower()
            port = host_port(host)
            own = (scheme, host_name(host), port if port is not None else DEFAULT_PORTS[scheme])
            if origin_of(source) != own:
                return 403, (
                    f"cross-origin request refused: it comes from {source!r}, not from this "
                    f"app's own pages ({own[0]}://{host})."
                )
        elif headers.get("sec-fetch-site", "same-origin") not in ("same-origin", "none"):
            return 403, "cross-site request refused: it does not come from this app's own pages."
        return None


async def _send_json(send: Any, status: int, message: str) -> None:
    import json

    body = json.dumps({"detail": message}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(b"content-type", b"application/json"), *SECURITY_HEADERS],
        }
    )
    await send({"type": "http.response.body", "body": body})


class TooManyRequests(AppError):
    """Too many attempts from one client in the window (429, with ``Retry-After``)."""

    status = 429

    def __init__(self, message: str, retry_after: float) -> None:
        super().__init__(message, retry_after=retry_after)


@dataclass(frozen=True)
class RateLimit:
    """At most ``limit`` counted attempts per client in any ``window`` seconds."""

    name: str
    limit: int
    window: float
    what: str


PASSWORD_LIMIT = RateLimit("password", 5, 60.0, "wrong experimenter passwords")
STUDY_LIMIT = RateLimit("study", 10, 600.0, "new studies")
SESSION_LIMIT = RateLimit("session", 60, 600.0, "new sessions")
JOIN_LIMIT = RateLimit("join", 60, 600.0, "study joins")
LIMITS = {limit.name: limit for limit in (PASSWORD_LIMIT, STUDY_LIMIT, SESSION_LIMIT, JOIN_LIMIT)}
"""The rate limits by name (``create_app(rate_limits={"session": (limit, window)})``
changes one)."""


class RateLimits:
    """Attempts per client, counted in the store (shared by every worker process).

    Args:
        store: the database the counts live in.
        overrides: ``{name: (limit, window seconds)}`` replacing limits of :data:`LIMITS`.
    """

    def __init__(
        self, store: Store, overrides: Mapping[str, tuple[int, float]] | None = None
    ) -> None:
        self.store = store
        self.overrides = dict(overrides or {})
        unknown = sorted(set(self.overrides) - set(LIMITS))
        if unknown:
            raise InputError(
                f"unknown rate limit(s) {', '.join(map(repr, unknown))}; expected some of "
                f"{', '.join(LIMITS)}."
            )

    def resolve(self, limit: RateLimit) -> RateLimit:
        """``limit`` with its override, if any."""
        if limit.name not in self.overrides:
            return limit
        count, window = self.overrides[limit.name]
        return replace(limit, limit=int(count), window=float(window))

    def check(self, limit: RateLimit, client: str) -> None:
        """Raise :class:`TooManyRequests` if ``client`` used up ``limit``."""
        limit = self.resolve(limit)
        retry = self.store.rate_retry_after(limit.name, client, limit.limit, limit.window)
        if retry is not None:
            raise TooManyRequests(
                f"too many {limit.what} from this client (at most {limit.limit} in "
                f"{limit.window:.0f} s); try again in {retry:.0f} s.",
                retry,
            )

    def count(self, limit: RateLimit, client: str) -> None:
        """Count one attempt of ``client``."""
        self.store.rate_count(limit.name, client, time.time())


# ----- tokens ---------------------------------------------------------------------------
def new_token() -> str:
    """An unguessable token (256 bits)."""
    return secrets.token_urlsafe(32)


def token_hash(token: str) -> str:
    """What the store keeps of a token."""
    return hashlib.sha256(token.encode()).hexdigest()


def check_token(token: str | None, stored_hash: str) -> None:
    """Raise :class:`Forbidden` unless ``token`` hashes to ``stored_hash``."""
    if not token or not hmac.compare_digest(token_hash(token), stored_hash):
        raise Forbidden(
            "this session belongs to the browser that started it: open its resume link "
            "(offered on the session's pages) to continue it here."
        )


def participant_key(store: Any, participant_id: str, config: dict) -> bytes:
    """The key of a participant's opaque ids: kept with the participant (participants of
    older databases: the hash of their token, which the store alone holds)."""
    if "media_key" in config:
        return bytes.fromhex(config["media_key"])
    stored = store.participant(participant_id)
    return stored[1].encode() if stored else b""


def opaque_id(key: bytes, what: str) -> str:
    """A participant's id of ``what`` (a session's media or query): the same each time,
    meaningless without the key (96 bits of HMAC-SHA256)."""
    return hmac.new(key, what.encode(), hashlib.sha256).hexdigest()[:24]
