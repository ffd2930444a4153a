"""Web app sessions and uploads without a browser: private folders, idle clean-up, upload limits and
messages, re-use between runs, and the [ui] extra's message."""

import io
import time

import numpy as np
import pytest
from PIL import Image

from rig2wave.errors import InputError, MissingDependencyError
from rig2wave.ui.sessions import SessionStore
from rig2wave.ui.workflow import Limits, decode_image


def _png(arr):
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def test_sessions_are_private_and_cleaned_up(tmp_path):
    store = SessionStore(tmp_path / "root", ttl_s=10)
    ta, a = store.get(None)
    tb, b = store.get(None)
    assert ta != tb and a.folder != b.folder and a.folder.parent == b.folder.parent == tmp_path / "root"
    assert ta not in str(a.folder) and store.get(ta)[1] is a  # the folder name does not reveal the token
    assert store.get("forged-token")[1] not in (a, b)
    (a.folder / "x.png").write_bytes(b"1")
    a.touched = time.time() - 11
    assert store.cleanup() == [ta] and not a.folder.exists() and b.folder.exists()
    b.progress.state = "running"  # a running job is never removed
    b.touched = time.time() - 100
    assert tb not in store.cleanup() and b.folder.exists()
    store.close()
    assert not b.folder.exists()


def test_upload_limits_and_messages():
    lim = Limits(max_upload_bytes=2000, max_side_px=100)
    with pytest.raises(InputError, match="not a readable image"):
        decode_image(b"this is text, renamed .png", lim)
    with pytest.raises(InputError, match="empty"):
        decode_image(b"", lim)
    with pytest.raises(InputError, match="more than the limit"):
        decode_image(b"x" * 2001, lim)
    with pytest.raises(InputError, match="largest side accepted is 100"):
        decode_image(_png(np.zeros((10, 120, 3), np.uint8)), Limits(max_side_px=100))
    png = _png(np.full((40, 50, 3), 7, np.uint8))
    with pytest.raises(InputError, match="not a readable image"):
        decode_image(png[: len(png) // 2], Limits())  # truncated
    assert decode_image(png, Limits()).shape == (40, 50, 3)


def test_ui_command_names_the_extra(monkeypatch, capsys):
    import builtins

    from rig2wave.cli import main

    real = builtins.__import__

    def no_starlette(name, *a, **k):
        if name.split(".")[0] in ("starlette", "uvicorn"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_starlette)
    import sys
    for m in [m for m in sys.modules if m.split(".")[0] in ("starlette", "uvicorn")]:
        monkeypatch.delitem(sys.modules, m)
    assert main(["ui", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "pip install -e '.[ui]'" in err and err.count("\n") == 1
    assert MissingDependencyError


def test_core_never_imports_the_ui():
    import subprocess
    import sys

    code = ("import sys, rig2wave.cli, rig2wave.animate, rig2wave.build, rig2wave.edit; "
            "bad = [m for m in sys.modules if m.startswith(('rig2wave.ui', 'starlette', 'uvicorn'))]; "
            "print(bad); sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_progress_observer_sees_every_step():
    from rig2wave import runtime

    seen = []
    with runtime.observe(lambda d, n, t: seen.append((d, n, t))):
        assert list(runtime.progress(range(3), "frames", quiet=True)) == [0, 1, 2]
    assert seen == [("frames", 0, 3), ("frames", 1, 3), ("frames", 2, 3), ("frames", 3, 3)]
    assert list(runtime.progress(range(2), "x", quiet=True)) == [0, 1] and len(seen) == 4  # outside: nothing


def test_busy_port_is_one_line(capsys):
    import socket

    from rig2wave.cli import main

    pytest.importorskip("uvicorn")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["ui", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error: cannot listen on 127.0.0.1:") and err.count("\n") == 1


def test_http_limits_hosts_and_private_files(tmp_path, serve_ui):
    """The real server over HTTP (no browser): an oversized upload is a 413 with a one-line JSON error, a
    foreign Host header is refused, the page loads nothing from elsewhere, files are per session."""
    pytest.importorskip("starlette")
    pytest.importorskip("uvicorn")
    from rig2wave.ui.app import STATIC

    with serve_ui(str(tmp_path), limits=Limits(max_upload_bytes=1000)) as (port, _store):
        _http_checks(port, STATIC)


def _http_checks(port, STATIC):
    import http.client
    import json
    import re

    def call(method, path, body=None, headers=None):
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        c.request(method, path, body=body, headers=headers or {})
        r = c.getresponse()
        return r.status, r.read(), r.getheader("set-cookie")

    status, body, cookie = call("POST", "/api/drawing", b"x" * 5000)
    assert status == 413 and "more than the limit of" in json.loads(body)["error"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie.replace("Strict", "strict")
    status, body, _ = call("POST", "/api/drawing", b"GIF89a garbage")
    assert status == 400 and json.loads(body)["error"].count("\n") == 0
    assert call("GET", "/", headers={"Host": "attacker.example"})[0] == 400
    assert call("GET", "/static/../app.py")[0] == 404
    status, page, _ = call("GET", "/")
    assert status == 200
    assets = page.decode() + "".join((STATIC / n).read_text() for n in ("app.js", "app.css"))
    assert not re.search(r"(src|href)=[\"']?(https?:)?//", assets) and "@import" not in assets
    assert "fonts.googleapis" not in assets and "@font-face" not in assets
    status, body, _ = call("GET", "/api/download/character.zip")
    assert status == 400 and "build the character first" in json.loads(body)["error"]
