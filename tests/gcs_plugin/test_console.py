"""The web console in a real browser (Debian's headless Chromium via Playwright): the token
flow (printed URL -> cookie -> page without the token), what the page shows and sends, and a
page of another origin on the same machine that cannot drive it (the rest of the access checks:
test_console_security.py)."""

from __future__ import annotations

import asyncio
import contextlib
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from gcs_plugin.errors import UsageError
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.console import ConsoleModel, ConsoleServer, VehicleView
from gcs_plugin.operator.session import Session, SessionState
from gesture.classifier import GestureReading
from gesture.synthetic_hands import HandSynthesizer
from tests.conftest import REPO, SHARED_DATA

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = REPO / "tests" / "artifacts"
LAUNCH_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run"]


def make_model() -> tuple[Session, ConsoleModel]:
    session = Session((640, 480))
    session.handle(OperatorCommand("takeoff", 0.0))
    model = ConsoleModel(session, canvas_width_m=6.0, spacing_m=0.1)
    photo = cv2.imread(str(SHARED_DATA / "gestures" / "images" / "one.png"))
    photo = cv2.resize(photo, (640, 480))
    ok, jpeg = cv2.imencode(".jpg", photo)
    assert ok
    model.set_frame(jpeg.tobytes())
    hand = HandSynthesizer(np.random.default_rng(4)).hand("one", (320.0, 200.0), 0.5, 0.0)
    reading = GestureReading("one", 0.93)  # what the classifier would say (tested elsewhere)
    model.set_hand(hand.landmarks_norm, reading.gesture, reading.confidence)
    model.set_vehicle(VehicleView("px4:1", (0.0, 0.0, 5.0), "AUTO.LOITER", True, 0.82, True,
                                  (3, 40)))
    model.set_vehicle(VehicleView("px4:2", (2.0, 1.0, 5.5), "AUTO.MISSION", True, 0.64, False,
                                  (5, 40)))
    model.planned_enu_m = [[[0, 0, 5], [3, 0, 5], [3, 0, 8], [0, 0, 8]]]
    return session, model, reading


async def _pump(server: ConsoleServer, session: Session) -> None:
    while True:
        cmd = await server.commands.get()
        session.handle(cmd)


def require_chromium() -> None:
    """Chromium is needed: in CI (CI=true, which .ci/run's caller sets) its absence is a
    failure, since .ci/run installs it; on a developer's machine it skips, saying how to get it."""
    missing = None if Path(CHROMIUM).exists() else f"{CHROMIUM} is missing"
    if missing is None:
        try:
            import playwright.async_api  # noqa: F401
        except ImportError as exc:
            missing = f"playwright is not installed ({exc})"
    if missing is None:
        return
    if os.environ.get("CI", "").strip().lower() in ("true", "1", "yes"):
        pytest.fail(f"browser test in CI: {missing}; .ci/run installs Debian's chromium "
                    "(apt-get install -y chromium) and make setup installs playwright")
    pytest.skip(f"{missing}: run `bash tools/ensure_chromium.sh` as root "
                "(apt-get install chromium) to run the browser test")


@pytest.mark.browser
def test_console_in_headless_chromium():
    require_chromium()
    asyncio.run(asyncio.wait_for(_browser_session(), timeout=120))


async def _browser_session():
    from playwright.async_api import async_playwright

    session, model, reading = make_model()
    server = ConsoleServer(model, rate_hz=15.0, clock=lambda: 100.0 + server.messages_sent / 15)
    url = await server.start()
    pump = asyncio.create_task(_pump(server, session))
    try:
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
            stranger = await browser.new_page()  # no cookie: the page is refused
            assert (await stranger.goto(server.base_url)).status == 401
            context = await browser.new_context(viewport={"width": 1200, "height": 1100})
            page = await context.new_page()
            first = await page.goto(url)
            # the token was traded for a cookie and dropped from the address bar
            assert first.status == 200 and page.url == server.base_url
            assert first.request.redirected_from.url == url
            assert await page.evaluate("document.cookie") == ""  # HttpOnly
            [cookie] = await page.context.cookies()
            assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"
            assert cookie["value"] == server.token
            await page.wait_for_function(
                "document.getElementById('state').textContent === 'airborne'", timeout=10000)
            assert await page.text_content("#gesture") == reading.gesture == "one"
            assert f"{100 * reading.confidence:.0f} %" in await page.text_content("#confidence")
            # the index fingertip's landmark dot is drawn in red over the camera image
            tip = model.hand_norm[8] * [640, 480]
            rgb = await page.evaluate(
                f"Array.from(document.getElementById('camera').getContext('2d')"
                f".getImageData({tip[0]:.0f}, {tip[1]:.0f}, 1, 1).data)")
            assert rgb[0] > 200 and rgb[1] < 80 and rgb[2] < 80, rgb
            # a refused command shows with its reason
            session.handle(OperatorCommand("takeoff", 1.0))
            await page.wait_for_function(
                "document.getElementById('refusal').textContent.includes('cannot take off')",
                timeout=5000)
            # practice target + mouse drawing (the second input) reach the session
            await page.select_option("#target", "square")
            box = await page.locator("#drawing").bounding_box()
            x0, y0 = box["x"] + 100, box["y"] + 100
            await page.mouse.move(x0, y0)
            await page.mouse.down()
            for i in range(1, 30):
                await page.mouse.move(x0 + 10 * i, y0 + 3 * i)
            await page.mouse.up()
            for _ in range(200):
                if session.strokes:
                    break
                await asyncio.sleep(0.02)
            assert len(session.strokes) == 1 and session.state is SessionState.DRAWING
            stroke = session.strokes[0]
            assert stroke.points_px[0] == pytest.approx([100, 100], abs=2)
            assert stroke.points_px[-1] == pytest.approx([390, 187], abs=2)
            assert all(c.source == "mouse" for c in [session.last_command])
            assert model.target["shape"] == "square"
            await page.wait_for_function(
                "window.consoleStats.last.drawing.raw_px.length === 1 && "
                "window.consoleStats.last.drawing.target !== null", timeout=5000)
            mid = stroke.points_px[len(stroke) // 2]
            px = await page.evaluate(
                f"Array.from(document.getElementById('drawing').getContext('2d')"
                f".getImageData({mid[0] - 3:.0f}, {mid[1] - 3:.0f}, 7, 7).data)")
            px = np.array(px).reshape(-1, 4)
            assert ((px[:, 0] > 180) & (px[:, 2] < 120) & (px[:, 3] > 0)).any() or \
                ((px[:, 2] > 180) & (px[:, 0] < 120) & (px[:, 3] > 0)).any()
            # swarm table and views
            rows = await page.locator("#drones tbody tr").all_text_contents()
            assert len(rows) == 2 and "AUTO.MISSION" in rows[1] and "64 %" in rows[1]
            assert "3/40" in rows[0] and "on" in rows[0]
            # updates arrive at >= 10 Hz
            await page.wait_for_function("window.consoleStats.messages > 30", timeout=10000)
            rate = await page.evaluate("window.consoleStats.rate_hz")
            assert rate >= 10.0, rate
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            await page.screenshot(path=str(ARTIFACTS / "console.png"), full_page=True)
            # another page on this machine (same site, so the browser sends the cookie along)
            # cannot open the WebSocket nor post a command: its Origin is not the console's
            attempts = await _cross_origin_attempts(page.context, server)
            assert attempts == {"ws": "refused", "post": "refused"}, attempts
            assert server.refused.get((403, "/ws")) and server.refused.get((403, "/api/command"))
            assert session.state is SessionState.DRAWING
            # a button reaches the session
            await page.click("#land_all")
            await page.wait_for_function(
                "document.getElementById('state').textContent === 'landing'", timeout=5000)
            assert session.state is SessionState.LANDING
            await browser.close()
    finally:
        pump.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await pump
        await server.stop()


EVIL_PAGE = """<!doctype html><title>another site</title><script>
window.result = {};
const target = "127.0.0.1:%d";
const ws = new WebSocket("ws://" + target + "/ws");
ws.onopen = () => { window.result.ws = "open"; ws.send(JSON.stringify(
  {type: "button", action: "hold_all"})); };
ws.onerror = () => { window.result.ws = window.result.ws || "refused"; };
fetch("http://" + target + "/api/command", {method: "POST", credentials: "include",
  mode: "no-cors", body: JSON.stringify({type: "button", action: "hold_all"})})
  .then(() => { window.result.post = "sent"; }, () => { window.result.post = "failed"; });
</script>"""


async def _cross_origin_attempts(context, server: ConsoleServer) -> dict:
    """Load a page from another port of 127.0.0.1 that tries the console's WebSocket and API."""
    from aiohttp import web

    async def evil(_request: web.Request) -> web.Response:
        return web.Response(text=EVIL_PAGE % server.port, content_type="text/html")

    app = web.Application()
    app.router.add_get("/", evil)
    runner = web.AppRunner(app)
    await runner.setup()
    site = web.TCPSite(runner, "127.0.0.1", 0)
    await site.start()
    try:
        port = site._server.sockets[0].getsockname()[1]  # type: ignore[union-attr]
        page = await context.new_page()
        await page.goto(f"http://127.0.0.1:{port}/")
        await page.wait_for_function("window.result.ws && window.result.post", timeout=10000)
        out = await page.evaluate("window.result")
        await page.close()
    finally:
        await runner.cleanup()
    # the POST left the browser (no-cors hides the answer from the page); the server refused it
    if out.get("post") == "sent" and server.refused.get((403, "/api/command")):
        out["post"] = "refused"
    return out


def test_rate_below_ten_hz_is_refused():
    _, model, _ = make_model()
    with pytest.raises(UsageError, match=">= 10 Hz"):
        ConsoleServer(model, rate_hz=5.0)
