"""Who may use the console: a secret token, the Host it is reached by, the Origin it is used from.

The security model (README, "Console security"):

- Token. Every console has a secret token (`secrets.token_urlsafe(32)`, or one given), on every
  interface, loopback included: any web page the operator's browser opens can reach 127.0.0.1, so
  loopback is no boundary. The URL printed once at start carries it (`/?token=...`). The first
  visit with the token is answered with a redirect to `/` and a cookie holding the token
  (`HttpOnly`: page scripts cannot read it; `SameSite=Strict`: no other site's page makes the
  browser send it), so the token leaves the address bar and the history. Every other request —
  page, static files, `/api/*`, the WebSocket — must carry the cookie or an
  `Authorization: Bearer <token>` header (scripts). Without it: 401. The cookie is named per port
  (cookies do not separate ports), so two consoles on one machine do not clobber each other.
- Host. The `Host` header must be one of the names the console is reached by: the bound address
  (unless a wildcard), 127.0.0.1, localhost, [::1], or a name the operator passed, each with the
  console's port. Anything else (a DNS-rebinding page whose name now points at us) gets 421.
- Origin. A WebSocket and every state-changing HTTP request (not GET/HEAD/OPTIONS) coming from a
  browser (`Origin` present) must come from the console's own origin, `http://<Host>`: 403
  otherwise. Without an `Origin` (not a browser) they need the Bearer header: a cookie alone is
  not enough there.

The checks are plain functions of header values, so they are tested without a server; the
server (`server.ConsoleServer`) applies them in one middleware before any handler runs.
"""

from __future__ import annotations

import hmac
import ipaddress
import re
import secrets
from dataclasses import dataclass

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
WILDCARDS = ("0.0.0.0", "::", "")
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[a-z0-9]([a-z0-9-]{0,61}[a-z0-9])?"
                       r"(\.[a-z0-9]([a-z0-9-]{0,61}[a-z0-9])?)*\.?$", re.IGNORECASE)


def is_host(name: str) -> bool:
    """A bare host name or IP address (no scheme, port, path or blanks)."""
    try:
        ipaddress.ip_address(name[1:-1] if name.startswith("[") and name.endswith("]") else name)
        return True
    except ValueError:
        return bool(_HOSTNAME.match(name))


def new_token() -> str:
    """A fresh console token: 32 random bytes, URL-safe base64 (43 characters)."""
    return secrets.token_urlsafe(32)


def host_name(host: str) -> str:
    """`host` as it appears in a URL or a Host header: IPv6 in brackets, lower case."""
    h = host.strip().lower()
    if h.startswith("[") and h.endswith("]"):
        return h
    try:
        if ipaddress.ip_address(h).version == 6:
            return f"[{h}]"
    except ValueError:
        pass
    return h


def allowed_hosts(bind_host: str, port: int, names: tuple[str, ...] = ()) -> frozenset[str]:
    """Every `Host` header value the console answers: `name:port` (and bare names on port 80)."""
    base = {host_name(n) for n in (*LOOPBACK_NAMES, *names)}
    if bind_host not in WILDCARDS:
        base.add(host_name(bind_host))
    out = {f"{n}:{port}" for n in base}
    if port == 80:
        out |= base
    return frozenset(out)


@dataclass(frozen=True)
class AccessPolicy:
    """The console's checks for one bound port (see the module docstring)."""

    token: str
    port: int
    hosts: frozenset[str]

    @property
    def cookie_name(self) -> str:
        return f"dronepaint_console_{self.port}"

    def token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def host_ok(self, host_header: str | None) -> bool:
        return host_header is not None and host_name(host_header) in self.hosts

    def bearer(self, authorization: str | None) -> bool:
        """A valid `Authorization: Bearer <token>` header."""
        if not authorization:
            return False
        scheme, _, value = authorization.partition(" ")
        return scheme.lower() == "bearer" and self.token_ok(value.strip())

    def authenticated(self, cookie: str | None, authorization: str | None) -> bool:
        return self.token_ok(cookie) or self.bearer(authorization)

    def origin_ok(self, origin: str | None, host_header: str, authorization: str | None) -> bool:
        """For a WebSocket or a state-changing request: a browser's must be same-origin; one
        without `Origin` (a script) must authenticate with the Bearer header itself."""
        if origin is None:
            return self.bearer(authorization)
        return origin.strip().lower() == f"http://{host_name(host_header)}"
