"""The README cannot drift: every ```bash block runs as printed (set-up commands aside: `pip install` and
`pytest` are what CI itself runs), and blocks marked ``<!-- readme-test: parse ... -->`` (real weights, GPUs)
have every rig2wave command parsed by the real option parser."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

import pytest

from shared_paths import REPO

README = REPO / "README.md"
#: set-up commands the test does not run (CI runs them itself)
SETUP = ("pip", "pytest")


def blocks(text: str) -> list[tuple[str, str, int]]:
    """(kind "run" | "parse", code, line number) of every ```bash block; a block is "parse" when the line
    before its fence is a ``<!-- readme-test: parse ... -->`` comment."""
    out = []
    for m in re.finditer(r"(?m)^```bash\n(.*?)^```", text, re.S):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        kind = "parse" if before.startswith("<!-- readme-test: parse") else "run"
        out.append((kind, m.group(1), text.count("\n", 0, m.start()) + 1))
    return out


def commands(code: str) -> list[list[str]]:
    """The commands of a block: lines split on ``&&``, comments dropped, each as argv words."""
    out = []
    for line in code.splitlines():
        for part in line.split("&&"):
            words = shlex.split(part, comments=True)
            if words:
                out.append(words)
    return out


def runnable(code: str) -> str:
    """The block with its set-up commands (``pip install``, ``pytest``) removed, as a bash script."""
    lines = []
    for line in code.splitlines():
        kept = [p for p in line.split("&&") if shlex.split(p, comments=True)[:1] not in ([s] for s in SETUP)]
        lines.append("&&".join(kept).strip())
    return "\n".join(line for line in lines if line)


def rig2wave_argv(words: list[str]) -> list[str] | None:
    """The argv after ``rig2wave`` (also ``python -m rig2wave`` and ``torchrun ... -m rig2wave``), else None."""
    if words[0] == "rig2wave":
        return words[1:]
    if "-m" in words and words[words.index("-m") + 1: words.index("-m") + 2] == ["rig2wave"]:
        return words[words.index("-m") + 2:]
    return None


def test_block_parsing():
    text = "x\n```bash\npip install -e . && rig2wave demo --out o  # c\n```\n<!-- readme-test: parse -->\n```bash\n" \
           "torchrun --nproc_per_node 4 -m rig2wave train --out R\n```\n"
    (k1, c1, _), (k2, c2, _) = blocks(text)
    assert (k1, k2) == ("run", "parse")
    assert runnable(c1) == "rig2wave demo --out o  # c"
    assert [rig2wave_argv(w) for w in commands(c2)] == [["train", "--out", "R"]]


def test_every_block_is_known():
    found = blocks(README.read_text(encoding="utf-8"))
    assert [k for k, _, _ in found].count("run") >= 3, "the README lost its runnable try-outs"
    for kind, code, line in found:
        for words in commands(code):
            assert words[0] in SETUP + ("rig2wave", "python", "torchrun"), \
                f"README.md:{line}: unknown command {words[0]!r}; teach tests/test_readme.py or mark the block"


@pytest.mark.parametrize("code,line", [(c, n) for k, c, n in blocks(README.read_text(encoding="utf-8"))
                                       if k == "parse"])
def test_reference_blocks_parse(code, line):
    from rig2wave.cli import build_parser

    for words in commands(code):
        argv = rig2wave_argv(words)
        if argv is None:
            continue
        try:
            build_parser(only=argv[0]).parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"README.md:{line}: 'rig2wave {' '.join(argv)}' does not parse (exit {exc.code})")


@pytest.mark.slow
@pytest.mark.parametrize("code,line", [(c, n) for k, c, n in blocks(README.read_text(encoding="utf-8"))
                                       if k == "run"])
def test_tryouts_run_as_printed(code, line, tmp_path):
    script = runnable(code)
    if not script:
        pytest.skip("set-up commands only")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONUNBUFFERED": "1"}
    bindir = os.path.dirname(sys.executable)  # the rig2wave script of this environment
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, f"README.md:{line} failed (exit {r.returncode}):\n{script}\n{r.stderr[-3000:]}"
