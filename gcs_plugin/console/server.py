"""The console's web server (aiohttp): the static page, and one WebSocket per open page.

- Bound to 127.0.0.1 by default. Bound to any other address, it requires a token (generated if
  none is given): the page URL carries it as `?token=...`, and both the page and the WebSocket
  refuse requests without it (HTTP 403). On loopback a token is optional.
- Every `1 / rate_hz` seconds (default 15 Hz, at least 10 Hz) each WebSocket receives the model's
  JSON snapshot. The camera JPEG is included only when a new frame arrived since the last message
  to that page.
- From the page: `{"type": "button", "action": "hold_all"|"land_all"|"return_all"}`,
  `{"type": "mouse", "kind": "draw"|"pen_up", "u": px, "v": px}` (mouse drawing, the paper's
  baseline input) and `{"type": "target", "shape": "square"|"circle"|"triangle"|null}`.
  Each is checked and turned into an `OperatorCommand` (source "button"/"mouse") put on
  `commands`, an asyncio.Queue the live loop consumes; target changes apply to the model
  directly. Malformed messages are answered with `{"type": "error", "detail": ...}`.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import json
import secrets
import time
from collections.abc import Callable
from pathlib import Path

from aiohttp import WSMsgType, web

from gcs_plugin.console.model import ConsoleModel
from gcs_plugin.errors import UsageError
from gcs_plugin.session import OperatorCommand
from mission.evaluation import SHAPES

STATIC = Path(__file__).resolve().parent / "static"
BUTTONS = ("hold_all", "land_all", "return_all")
MIN_RATE_HZ = 10.0


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class ConsoleServer:
    """Serve `model` to browsers. `start()` returns the URL to open (with the token if any).

    clock: source of the `t_s` stamped on commands from the page (seconds, the session's clock).
    """

    def __init__(self, model: ConsoleModel, *, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None, rate_hz: float = 15.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if rate_hz < MIN_RATE_HZ:
            raise UsageError(f"console rate must be >= {MIN_RATE_HZ:g} Hz, got {rate_hz:g}")
        if not _is_loopback(host) and not token:
            token = secrets.token_urlsafe(16)
        self.model = model
        self.host = host
        self.port = port
        self.token = token
        self.rate_hz = rate_hz
        self.clock = clock
        self.commands: asyncio.Queue[OperatorCommand] = asyncio.Queue()
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()
        self.messages_sent = 0

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        q = f"?token={self.token}" if self.token else ""
        return f"http://{host}:{self.port}/{q}"

    def _authorized(self, request: web.Request) -> bool:
        if not self.token:
            return True
        given = request.query.get("token", "")
        return hmac.compare_digest(given.encode(), self.token.encode())

    async def start(self) -> str:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/static/{name}", self._static)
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

    async def _index(self, request: web.Request) -> web.StreamResponse:
        if not self._authorized(request):
            raise web.HTTPForbidden(text="console: missing or wrong token")
        return web.FileResponse(STATIC / "index.html")

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        path = (STATIC / name).resolve()
        if path.parent != STATIC or not path.is_file():
            raise web.HTTPNotFound()
        return web.FileResponse(path)

    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        if not self._authorized(request):
            raise web.HTTPForbidden(text="console: missing or wrong token")
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        self._sockets.add(ws)
        sender = asyncio.create_task(self._send_loop(ws))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    reply = self._on_message(msg.data)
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

    async def _send_loop(self, ws: web.WebSocketResponse) -> None:
        period = 1.0 / self.rate_hz
        last_frame = -1
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while not ws.closed:
            snap = self.model.snapshot(include_frame=self.model.frame_seq != last_frame)
            last_frame = self.model.frame_seq
            snap["type"] = "state"
            snap["rate_hz"] = self.rate_hz
            try:
                await ws.send_str(json.dumps(snap))
            except (ConnectionResetError, RuntimeError):
                return
            self.messages_sent += 1
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    def _on_message(self, data: str) -> dict | None:
        try:
            msg = json.loads(data)
            kind = msg["type"]
        except (json.JSONDecodeError, KeyError, TypeError):
            return {"type": "error", "detail": "message must be a JSON object with a 'type'"}
        t = self.clock()
        if kind == "button":
            action = msg.get("action")
            if action not in BUTTONS:
                return {"type": "error", "detail": f"unknown button {action!r}"}
            self.commands.put_nowait(OperatorCommand(kind=action, t_s=t, source="button"))
            return {"type": "ack", "action": action}
        if kind == "mouse":
            k = msg.get("kind")
            if k not in ("draw", "pen_up"):
                return {"type": "error", "detail": f"unknown mouse kind {k!r}"}
            pen = None
            if k == "draw":
                try:
                    pen = (float(msg["u"]), float(msg["v"]))
                except (KeyError, TypeError, ValueError):
                    return {"type": "error", "detail": "mouse draw needs numeric u, v"}
            self.commands.put_nowait(OperatorCommand(kind=k, t_s=t, pen_px=pen, source="mouse"))
            return None
        if kind == "target":
            shape = msg.get("shape")
            if shape is not None and shape not in SHAPES:
                return {"type": "error", "detail": f"unknown target shape {shape!r}"}
            self.model.set_target(shape)
            return {"type": "ack", "target": shape}
        return {"type": "error", "detail": f"unknown message type {kind!r}"}
