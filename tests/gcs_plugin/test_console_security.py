"""The console's access checks against a real server on loopback, with aiohttp's real HTTP and
WebSocket client: token -> cookie, 401 without it on every interface, Host (DNS rebinding) and
Origin (cross-site WebSocket / POST) refused, the camera frame only to authenticated clients."""

from __future__ import annotations

import asyncio

import aiohttp
import pytest

from gcs_plugin.errors import UsageError
from gcs_plugin.operator.console import ConsoleServer
from gcs_plugin.operator.console.access import allowed_hosts, host_name
from tests.gcs_plugin.test_console import make_model

PATHS = ("/", "/static/console.js", "/static/index.html", "/api/state")


def run(coro) -> None:
    asyncio.run(asyncio.wait_for(coro, 60))


async def _status(http: aiohttp.ClientSession, url: str, **kw) -> int:
    async with http.get(url, allow_redirects=False, **kw) as r:
        return r.status


async def _ws_status(http: aiohttp.ClientSession, url: str, **kw) -> int:
    try:
        async with http.ws_connect(url, **kw) as ws:
            await ws.receive_json(timeout=5)
            return 101
    except aiohttp.WSServerHandshakeError as exc:
        return exc.status


async def _cookie(http: aiohttp.ClientSession, server: ConsoleServer) -> dict[str, str]:
    """Open the printed URL (on 127.0.0.1) once: the cookie it sets."""
    url = f"http://127.0.0.1:{server.port}/?token={server.token}"
    async with http.get(url, allow_redirects=False) as r:
        assert r.status == 303 and r.headers["Location"] == "/"
        set_cookie = r.headers["Set-Cookie"]
        assert "HttpOnly" in set_cookie and "SameSite=Strict" in set_cookie
        assert server.token not in r.headers["Location"]
        return {k: m.value for k, m in r.cookies.items()}


@pytest.mark.parametrize("bind", ["127.0.0.1", "0.0.0.0"])
def test_no_token_no_console_on_any_interface(bind):
    run(_no_token(bind))


async def _no_token(bind: str) -> None:
    _, model, _ = make_model()
    async with ConsoleServer(model, host=bind) as server, aiohttp.ClientSession() as http:
        base = f"http://127.0.0.1:{server.port}"
        assert server.url == f"{base}/?token={server.token}" and len(server.token) >= 43
        for path in PATHS:
            assert await _status(http, base + path) == 401, path
            assert await _status(http, base + path, headers={
                "Authorization": "Bearer wrong-token-wrong-token"}) == 401, path
        assert await _status(http, base + "/?token=wrong") == 401
        assert await _ws_status(http, base + "/ws", headers={"Origin": base}) == 401
        assert await _ws_status(http, f"{base}/ws?token={server.token}",
                                headers={"Origin": base}) == 401  # the query is not a login
        async with http.post(base + "/api/command", json={"type": "button",
                                                          "action": "hold_all"}) as r:
            assert r.status == 401
        assert server.commands.empty()
        # with the cookie from the printed URL: everything opens
        cookies = await _cookie(http, server)
        for path in PATHS:
            assert await _status(http, base + path, cookies=cookies) == 200, path
        cookie_header = {"Cookie": "; ".join(f"{k}={v}" for k, v in cookies.items())}
        assert await _ws_status(http, base + "/ws", headers={**cookie_header,
                                                             "Origin": base}) == 101
        # a script: the Bearer header, no Origin
        bearer = {"Authorization": f"Bearer {server.token}"}
        assert await _status(http, base + "/api/state", headers=bearer) == 200
        assert await _ws_status(http, base + "/ws", headers=bearer) == 101


def test_wrong_host_and_cross_origin_are_refused():
    run(_host_origin())


async def _host_origin() -> None:
    _, model, _ = make_model()
    async with ConsoleServer(model, names=("studio.lan",)) as server, \
            aiohttp.ClientSession() as http:
        base = f"http://127.0.0.1:{server.port}"
        assert server.url.startswith(f"http://studio.lan:{server.port}/?token=")
        cookies = await _cookie(http, server)
        cookie = {"Cookie": "; ".join(f"{k}={v}" for k, v in cookies.items())}
        bearer = {"Authorization": f"Bearer {server.token}"}
        # DNS rebinding: a page of attacker.example whose name now points at 127.0.0.1
        for host in ("attacker.example", f"attacker.example:{server.port}", "127.0.0.1",
                     f"127.0.0.1:{server.port + 1}", f"localhost.attacker.example:{server.port}"):
            for path in PATHS:
                assert await _status(http, base + path, cookies=cookies,
                                     headers={"Host": host}) == 421, (host, path)
            assert await _ws_status(http, base + "/ws", headers={
                **bearer, "Host": host}) == 421, host
            assert await _status(http, f"{base}/?token={server.token}",
                                 headers={"Host": host}) == 421
        for host in (f"localhost:{server.port}", f"LOCALHOST:{server.port}",
                     f"[::1]:{server.port}", f"studio.lan:{server.port}"):
            assert await _status(http, base + "/", cookies=cookies,
                                 headers={"Host": host}) == 200, host
        # a WebSocket from another origin, even one carrying the cookie: 403
        for origin in ("http://evil.example", f"http://127.0.0.1:{server.port + 1}",
                       f"https://127.0.0.1:{server.port}", "null"):
            assert await _ws_status(http, base + "/ws", headers={
                **cookie, "Origin": origin}) == 403, origin
            assert await _ws_status(http, base + "/ws", headers={
                **bearer, "Origin": origin}) == 403, origin
            async with http.post(base + "/api/command", cookies=cookies,
                                 headers={"Origin": origin},
                                 json={"type": "button", "action": "land_all"}) as r:
                assert r.status == 403, origin
        # a cookie without an Origin is not a browser: it must use the Bearer header
        assert await _ws_status(http, base + "/ws", headers=cookie) == 403
        assert server.commands.empty()  # nothing refused reached the live loop
        # same-origin POST and the script's POST are carried out; a bad body is a 400
        async with http.post(base + "/api/command", cookies=cookies, headers={"Origin": base},
                             json={"type": "button", "action": "hold_all"}) as r:
            assert r.status == 200 and (await r.json())["action"] == "hold_all"
        async with http.post(base + "/api/command", headers=bearer,
                             data='{"type":"mouse","kind":"draw","u":"nan","v":1}') as r:
            assert r.status == 400 and "not a number" in (await r.json())["detail"]
        async with http.post(base + "/api/command", headers=bearer, data="x" * 100_000) as r:
            assert r.status == 413
        assert (await server.commands.get()).kind == "hold_all" and server.commands.empty()


def test_camera_frame_only_to_authenticated_clients():
    run(_frame())


async def _frame() -> None:
    _, model, _ = make_model()
    async with ConsoleServer(model) as server, aiohttp.ClientSession() as http:
        base = f"http://127.0.0.1:{server.port}"
        async with http.get(base + "/api/state") as r:
            assert r.status == 401 and "frame_jpeg_b64" not in await r.text()
        bearer = {"Authorization": f"Bearer {server.token}"}
        async with http.get(base + "/api/state", headers=bearer) as r:
            assert r.status == 200 and (await r.json())["frame_jpeg_b64"]
            assert r.headers["X-Frame-Options"] == "DENY"
        async with http.ws_connect(base + "/ws", headers=bearer) as ws:
            first = await ws.receive_json(timeout=5)
            assert first["type"] == "state" and first["frame_jpeg_b64"]
            second = await ws.receive_json(timeout=5)
            assert second["frame_jpeg_b64"] is None  # no new frame since


def test_allowed_hosts_and_bad_names():
    assert allowed_hosts("0.0.0.0", 8765) == {"127.0.0.1:8765", "localhost:8765",
                                              "[::1]:8765"}
    assert "192.168.1.5:8765" in allowed_hosts("192.168.1.5", 8765)
    assert "[fe80::1]:8765" in allowed_hosts("::", 8765, ("fe80::1",))
    assert "localhost" in allowed_hosts("127.0.0.1", 80)
    assert host_name("::1") == "[::1]" and host_name("LocalHost") == "localhost"
    _, model, _ = make_model()
    for bad in ("http://x", "x:80", "a b", "evil.example/path"):
        with pytest.raises(UsageError, match="not a host name"):
            ConsoleServer(model, names=(bad,))
    with pytest.raises(UsageError, match=r"0\.\.65535"):
        ConsoleServer(model, port=-1)
    with pytest.raises(UsageError, match="16 characters"):
        ConsoleServer(model, token="short")
