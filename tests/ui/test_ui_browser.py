"""The web app driven in a real headless Chromium (Debian's /usr/bin/chromium through Playwright; no browser
is downloaded): a bad upload shows its message, the bundled example is taken, one joint dragged, a hair
stroke painted, a short clip animated; the video element plays and every download is a valid file.
Screenshots of the page go to tmp (and to docs/figures/ with RIG2WAVE_UI_FIGURES=1, for the README).
Skips, with the reason, only when playwright, the [ui] extra or a chromium binary is missing."""

import io
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the [ui] extra is not installed (pip install -e '.[ui]')")
pytest.importorskip("uvicorn", reason="the [ui] extra is not installed (pip install -e '.[ui]')")
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e '.[ui-test]')")


CHROMIUM = next((p for p in (os.environ.get("RIG2WAVE_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium",
                             shutil.which("chromium-browser")) if p and Path(p).is_file()), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (Debian: apt-get install chromium)")

#: Flags that keep chromium off the (closed) network.
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage"]
FIGURES = Path(__file__).resolve().parents[2] / "docs" / "figures"


@pytest.fixture(scope="module")
def server(tmp_path_factory, serve_ui):
    with serve_ui(str(tmp_path_factory.mktemp("ui-work"))) as (port, store):
        yield f"http://127.0.0.1:{port}", store


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield b
        b.close()


def _shot(page, tmp, name):
    path = tmp / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    if os.environ.get("RIG2WAVE_UI_FIGURES") == "1":
        FIGURES.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, FIGURES / f"{name}.png")
    return path


def _canvas_point(page, x, y):
    """Client coordinates of drawing pixel (x, y) on the editor canvas."""
    page.locator("#editor").scroll_into_view_if_needed()
    box = page.locator("#editor").bounding_box()
    W = page.evaluate("app.W")
    H = page.evaluate("app.H")
    return box["x"] + x * box["width"] / W, box["y"] + y * box["height"] / H, box["width"] / W


def _wait_message(page, text, timeout):
    """Wait until the page says ``text`` (or shows an error, which then fails the test with its text)."""
    page.wait_for_function(
        "(t) => { const m = document.getElementById('message');"
        " return !m.hidden && (m.textContent.includes(t) || m.className === 'message'); }", arg=text, timeout=timeout)
    msg = page.text_content("#message")
    assert text in msg, msg


def test_the_page_end_to_end(server, browser, tmp_path):
    url, store = server
    # bypass_csp: playwright evaluates its waits as strings, which the page's CSP (no eval) forbids
    ctx = browser.new_context(viewport={"width": 1280, "height": 1000}, accept_downloads=True, bypass_csp=True)
    page = ctx.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    outside = []
    page.on("request", lambda r: None if r.url.startswith(url) or r.url.startswith("data:") or r.url.startswith("blob:")
            else outside.append(r.url))
    page.goto(url)

    # a text file renamed .png: a message in the page, no stack trace
    bad = tmp_path / "notes.png"
    bad.write_text("this is not a drawing\n")
    page.set_input_files("#upload", str(bad))
    msg = page.locator("#message")
    msg.wait_for(state="visible")
    page.wait_for_function("document.getElementById('message').textContent.length > 0")
    text = msg.text_content()
    assert "not a readable image" in text and "Traceback" not in text and "File \"" not in text

    # the bundled example
    page.click("#example")
    _wait_message(page, "example is ready", 60_000)
    assert page.evaluate("app.W") == 512 and page.is_visible("#editor")

    # drag one joint (the right elbow) by (+24, +12) drawing pixels
    x0, y0 = page.evaluate("app.joints.right_elbow")
    cx, cy, s = _canvas_point(page, x0, y0)
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 12 * s, cy + 6 * s, steps=3)
    page.mouse.move(cx + 24 * s, cy + 12 * s, steps=3)
    page.mouse.up()
    x1, y1 = page.evaluate("app.joints.right_elbow")
    assert abs(x1 - (x0 + 24)) < 1.5 and abs(y1 - (y0 + 12)) < 1.5

    # one hair stroke over the hair on the character's left (image right)
    page.select_option("#tool", "hair_front+")
    hx, hy, _ = _canvas_point(page, 330, 150)
    page.mouse.move(hx, hy)
    page.mouse.down()
    page.mouse.move(hx, hy + 40 * s, steps=5)
    page.mouse.up()
    assert page.evaluate("app.dirty.hair_front") is True
    _shot(page, tmp_path, "ui_editor")

    # a short clip
    page.select_option("#size", "128")
    page.fill("#frames", "10")
    page.select_option("#motion", "wave")
    page.click("#animate")
    _wait_message(page, "animation ready", 150_000)
    assert page.evaluate("document.getElementById('message').className") == "message ok"
    page.wait_for_function("(() => { const v = document.getElementById('video');"
                           " return v.readyState >= 2 && v.videoWidth === 128 && v.currentTime > 0; })()",
                           timeout=20_000)
    assert page.evaluate("!document.getElementById('video').paused")
    assert page.is_visible("#turntable")
    page.fill("#turn", "2")
    page.dispatch_event("#turn", "input")
    assert page.evaluate("app.turn") == 2
    _shot(page, tmp_path, "ui_animation")

    # the character was built with the moved joint and the painted hair
    ws = next(iter(store._sessions.values()))
    import yaml

    cfg = yaml.safe_load((ws.folder / "char_cfg.yaml").read_text())
    elbow = next(j["loc"] for j in cfg["skeleton"] if j["name"] == "right_elbow")
    assert abs(elbow[0] - x1) <= 1 and abs(elbow[1] - y1) <= 1
    from PIL import Image

    hair = Image.open(ws.folder / "hair_front.png")
    assert hair.getpixel((330, 170)) == 255

    # downloads: real clicks for one, the same session's requests for the rest
    with page.expect_download() as dl:
        page.click(".downloads a[data-name='video.gif']")
    gif = Path(dl.value.path()).read_bytes()
    assert gif[:6] == b"GIF89a" and 2 <= Image.open(io.BytesIO(gif)).n_frames <= 10  # equal frames may merge
    files = {n: page.request.get(url + page.get_attribute(f".downloads a[data-name='{n}']", "href")).body()
             for n in ("video.mp4", "character.glb", "guidance.zip", "character.zip")}
    assert files["video.mp4"][4:8] == b"ftyp"
    assert files["character.glb"][:4] == b"glTF"
    with zipfile.ZipFile(io.BytesIO(files["guidance.zip"])) as z:
        names = z.namelist()
        assert "guidance/meta.json" in names and "guidance/coarse/0009.png" in names and z.testzip() is None
    with zipfile.ZipFile(io.BytesIO(files["character.zip"])) as z:
        assert {"character/character.json", "character/character.glb"} <= set(z.namelist()) and z.testzip() is None

    # edit propagation: repaint a stripe of the dress, propagate it to every frame
    page.select_option("#tool", "paint")
    px, py, _ = _canvas_point(page, 236, 250)
    page.mouse.move(px, py)
    page.mouse.down()
    page.mouse.move(px + 40 * s, py, steps=4)
    page.mouse.up()
    assert page.evaluate("app.painted") and page.is_visible("#propagate")
    page.click("#propagate")
    _wait_message(page, "edit propagated", 120_000)
    assert "run=2" in page.get_attribute("#video", "src")
    edit = (ws.folder / "animation" / "edit" / "edit.json").read_text()
    assert '"outside_silhouette_px": 0' in edit
    coarse = np.asarray(Image.open(ws.folder / "animation" / "guidance" / "coarse" / "0000.png")).astype(int)
    assert (np.abs(coarse - (60, 150, 90)).max(axis=2) < 30).sum() > 5  # the green stripe is in frame 0
    shown = np.asarray(Image.open(ws.folder / "image.png").convert("RGB")).astype(int)  # the page's reference now
    assert (np.abs(shown[245:256, 240:270] - (60, 150, 90)).max(axis=2) < 30).mean() > 0.5

    assert errors == [] and outside == []

    # a second browser session cannot see the first one's files
    other = browser.new_context()
    r = other.request.get(f"{url}/api/download/video.mp4")
    assert r.status == 400 and "animate first" in r.json()["error"]
    other.close()
    ctx.close()
