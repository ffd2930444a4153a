"""Progress bars: drawn only when stderr is a terminal; --quiet and runtime.output silence them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rig2wave import runtime

SCRIPT = "from rig2wave.runtime import progress\nfor _ in progress(range(50), 'work', total=50): pass\n"


def _env() -> dict:
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    return {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}


def test_no_bars_when_stderr_is_a_pipe():
    r = subprocess.run([sys.executable, "-c", SCRIPT], stderr=subprocess.PIPE, env=_env(), timeout=60)
    assert r.returncode == 0
    assert r.stderr == b""


def test_bars_on_a_terminal():
    pty = pytest.importorskip("pty")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a real terminal has a size
    try:
        r = subprocess.run([sys.executable, "-c", SCRIPT], stderr=slave, env=_env(), timeout=60)
        os.close(slave)
        slave = -1
        out = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    finally:
        os.close(master)
        if slave >= 0:
            os.close(slave)
    assert r.returncode == 0
    assert b"work:" in out and b"/50" in out  # leave=False clears the bar at the end


def test_cli_command_draws_no_bars_into_a_pipe(tmp_path):
    """`rig2wave motions --preview` runs a progress loop ('retarget'): its stderr log holds only its lines."""
    r = subprocess.run([sys.executable, "-m", "rig2wave", "motions", "--preview", str(tmp_path / "p"), "idle", "wave"],
                       stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=_env(), timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.decode().splitlines() == [f"wrote {tmp_path / 'p' / n}" for n in ("idle.gif", "wave.gif",
                                                                                      "motions.png")]


def test_output_context_forces_or_silences(capsys, monkeypatch):
    monkeypatch.setattr(runtime, "QUIET", False)  # CLI tests in the same process set it
    with runtime.output(progress=True):
        list(runtime.progress(range(3), "forced", total=3))
    assert "forced" in capsys.readouterr().err
    with runtime.output(progress=True, quiet=True):
        list(runtime.progress(range(3), "silenced", total=3))
        runtime.info("hello")
    assert capsys.readouterr().err == ""
    with runtime.output(progress=False):
        list(runtime.progress(range(3), "never", total=3))
        runtime.info("still informs")
    assert capsys.readouterr().err == "still informs\n"
    list(runtime.progress(range(3), "capsys is no tty", total=3))
    assert capsys.readouterr().err == ""
