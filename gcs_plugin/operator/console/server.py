"""The console's web server (aiohttp): the page, its static files, a small API, one WebSocket
per open page.

- Access (`access.py`, README "Console security"): a secret token on every interface, exchanged
  at the first visit of the printed URL (`/?token=...`) for an HttpOnly, SameSite=Strict cookie
  and a redirect to `/`; every request needs the cookie or `Authorization: Bearer <token>` (401);
  the `Host` must be one the console is reached by (421); a WebSocket or POST from a browser must
  be same-origin (403). So the camera frame (`frame_jpeg_b64`) reaches authenticated clients only.
- Every `1 / rate_hz` seconds (default 15 Hz, at least 10 Hz) each WebSocket receives the model's
  JSON snapshot. The camera JPEG is included only when a new frame arrived since the last message
  to that page.
- Incoming messages (`messages.py`): buttons, mouse drawing, practice target. Each is checked;
  a bad one is answered `{"type": "error", "detail": ...}` and changes nothing. Buttons and mouse
  samples become `OperatorCommand`s (source "button"/"mouse") in `commands` (`inbox.CommandInbox`:
  buttons first, never refused); target changes apply to the model directly.
- API for scripts: `GET /api/state` (the snapshot, with the frame), `POST /api/command` (one
  message as its JSON body; 200 with the reply, 400 with the error).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from aiohttp import WSMsgType, web

from gcs_plugin.errors import UsageError
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.console.access import (
    SAFE_METHODS,
    WILDCARDS,
    AccessPolicy,
    allowed_hosts,
    host_name,
    is_host,
    new_token,
)
from gcs_plugin.operator.console.inbox import CommandInbox
from gcs_plugin.operator.console.messages import (
    MAX_MESSAGE_BYTES,
    BadMessage,
    ButtonPress,
    MouseEvent,
    parse_message,
)
from gcs_plugin.operator.console.model import ConsoleModel

STATIC = Path(__file__).resolve().parent / "static"
MIN_RATE_HZ = 10.0
SECURITY_HEADERS = {"X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
                    "X-Content-Type-Options": "nosniff", "Cache-Control": "no-store"}


class ConsoleServer:
    """Serve `model` to browsers. `start()` returns the URL to open, with the token.

    host: address to bind (default loopback; "0.0.0.0" for every interface).
    names: further host names or addresses the console is reached by (e.g. the machine's LAN
        address when bound to 0.0.0.0); only these, the bound address and loopback pass the
        Host check.
    token: the secret (default: a new random one).
    clock: source of the `t_s` stamped on commands from the page (seconds, the session's clock).
    max_pending: mouse samples that may wait for the live loop (buttons always pass).
    """

    def __init__(self, model: ConsoleModel, *, host: str = "127.0.0.1", port: int = 0,
                 names: Sequence[str] = (), token: str | None = None, rate_hz: float = 15.0,
                 clock: Callable[[], float] = time.monotonic, max_pending: int = 256) -> None:
        if not rate_hz >= MIN_RATE_HZ:
            raise UsageError(f"console rate must be >= {MIN_RATE_HZ:g} Hz, got {rate_hz:g}")
        if not 0 <= port < 65536:
            raise UsageError(f"console port must be 0..65535, got {port}")
        if token is not None and len(token) < 16:
            raise UsageError("console token must have at least 16 characters")
        bad = [n for n in (host, *names) if n not in WILDCARDS and not is_host(n)]
        if bad:
            raise UsageError(f"console: {bad[0]!r} is not a host name or address (no scheme, "
                             "port or path)")
        self.model = model
        self.host = host
        self.port = port
        self.names = tuple(names)
        self.token = token or new_token()
        self.rate_hz = rate_hz
        self.clock = clock
        self.commands = CommandInbox(max_pending)
        self.policy: AccessPolicy | None = None
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self.messages_sent = 0
        #: requests refused: {(status, path): count}
        self.refused: dict[tuple[int, str], int] = {}

    @property
    def base_url(self) -> str:
        name = self.names[0] if self.names else (
            "127.0.0.1" if self.host in WILDCARDS else self.host)
        return f"http://{host_name(name)}:{self.port}/"

    @property
    def url(self) -> str:
        """The URL to open once: it carries the token (print it once, never journal it)."""
        return f"{self.base_url}?token={self.token}"

    async def start(self) -> str:
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_MESSAGE_BYTES)
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/api/state", self._api_state)
        app.router.add_post("/api/command", self._api_command)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise UsageError(f"console: cannot listen on {self.host}:{self.port}: {exc}") from exc
        sockets = site._server.sockets if site._server else []  # type: ignore[union-attr]
        if sockets:
            self.port = sockets[0].getsockname()[1]
        self.policy = AccessPolicy(self.token, self.port,
                                   allowed_hosts(self.host, self.port, self.names))
        return self.url

    async def stop(self) -> None:
        for ws in list(self._sockets):
            await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    async def __aenter__(self) -> ConsoleServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # ---- access ----------------------------------------------------------------------------
    def _refuse(self, request: web.Request, status: int, text: str) -> web.Response:
        key = (status, request.path)
        self.refused[key] = self.refused.get(key, 0) + 1
        headers = {"WWW-Authenticate": "Bearer"} if status == 401 else {}
        return web.Response(status=status, text=f"console: {text}\n", headers=headers)

    @web.middleware
    async def _guard(self, request: web.Request, handler) -> web.StreamResponse:
        policy = self.policy
        assert policy is not None
        host = request.headers.get("Host")
        if not policy.host_ok(host):
            return self._refuse(request, 421, f"unknown Host {str(host)[:80]!r}")
        if request.path == "/" and "token" in request.query:
            return self._exchange_token(request, policy)
        auth = request.headers.get("Authorization")
        if not policy.authenticated(request.cookies.get(policy.cookie_name), auth):
            return self._refuse(request, 401, "not authenticated: open the URL with the token "
                                "printed at start, or send 'Authorization: Bearer <token>'")
        if (request.method not in SAFE_METHODS or request.path == "/ws") and \
                not policy.origin_ok(request.headers.get("Origin"), str(host), auth):
            return self._refuse(request, 403, "cross-origin request refused")
        resp = await handler(request)
        if not isinstance(resp, web.WebSocketResponse):
            resp.headers.update(SECURITY_HEADERS)
        return resp

    def _exchange_token(self, request: web.Request, policy: AccessPolicy) -> web.Response:
        """First visit: the token from the query becomes a cookie; redirect to drop the query."""
        if not policy.token_ok(request.query.get("token")):
            return self._refuse(request, 401, "wrong token")
        resp = web.Response(status=303, headers={"Location": "/", **SECURITY_HEADERS})
        resp.set_cookie(policy.cookie_name, self.token, httponly=True, samesite="Strict",
                        path="/")
        return resp

    # ---- pages -----------------------------------------------------------------------------
    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html")

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        path = (STATIC / name).resolve()
        if path.parent != STATIC or not path.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(path)

    async def _api_state(self, request: web.Request) -> web.Response:
        return web.json_response(self._snapshot(include_frame=True))

    async def _api_command(self, request: web.Request) -> web.Response:
        reply = self.on_message(await request.read())
        status = 400 if reply is not None and reply["type"] == "error" else 200
        return web.json_response(reply or {"type": "ok"}, status=status)

    # ---- WebSocket -------------------------------------------------------------------------
    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=16 * MAX_MESSAGE_BYTES)
        await ws.prepare(request)
        self._sockets.add(ws)
        sender = asyncio.create_task(self._send_loop(ws))
        try:
            async for msg in ws:
                if msg.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                    reply = self.on_message(msg.data)
                    if reply is not None:
                        await ws.send_str(json.dumps(reply))
                elif msg.type == WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender
            self._sockets.discard(ws)
        return ws

    def _snapshot(self, include_frame: bool) -> dict:
        snap = self.model.snapshot(include_frame=include_frame)
        snap["type"] = "state"
        snap["rate_hz"] = self.rate_hz
        return snap

    async def _send_loop(self, ws: web.WebSocketResponse) -> None:
        period = 1.0 / self.rate_hz
        last_frame = -1
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while not ws.closed:
            snap = self._snapshot(include_frame=self.model.frame_seq != last_frame)
            last_frame = self.model.frame_seq
            try:
                await ws.send_str(json.dumps(snap))
            except (ConnectionResetError, RuntimeError):
                return
            self.messages_sent += 1
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    def on_message(self, data: str | bytes) -> dict | None:
        """Handle one incoming message; the reply to send (None: nothing to say)."""
        try:
            msg = parse_message(data, self.model.session.image_size_px)
        except BadMessage as exc:
            return {"type": "error", "detail": str(exc)}
        t = self.clock()
        if isinstance(msg, ButtonPress):
            self.commands.put(OperatorCommand(kind=msg.action, t_s=t, source="button"))
            return {"type": "ack", "action": msg.action}
        if isinstance(msg, MouseEvent):
            if not self.commands.put(OperatorCommand(kind=msg.kind, t_s=t, pen_px=msg.pen_px,
                                                     source="mouse")):
                return {"type": "error", "detail": f"console busy: {self.commands.max_pending} "
                                                   "mouse samples waiting, this one dropped"}
            return None
        self.model.set_target(msg.shape)
        return {"type": "ack", "target": msg.shape}
