"""The guides' code blocks run: every ```python and ```bash block of a docs page, in order.

The convention (also in docs/contributing-docs.md):

- ```python blocks run in one namespace per page; ```bash blocks run with ``bash -euo pipefail``;
  both in one fresh working folder per page, with ``.venv/bin`` first on ``PATH``. The folder
  holds links to the checkout's ``terrain/``, ``models/``, ``bridge/``, ``experiments/`` and
  ``unreal_plugin/`` (its ``make cpp`` build), so a
  page can read them as a reader in a checkout would (write your outputs under ``out/``), and
  ``.venv`` links to the running venv (``.venv/bin/mjtestbed`` works as in a checkout).
- A fence whose info string holds ``norun`` (```` ```bash norun ````) is shown, not run: only for
  what cannot run in CI (a GPU, Unreal, a live viewer, a long server).
- A fence whose info string holds ``file=NAME`` (```` ```toml file=space.toml ````) is written
  to ``NAME`` in the page's folder before the blocks after it run.
- Output shown to the reader goes in ```text blocks; other languages are never run. A
  ```` ```text output ```` block is checked: it must be what the run block just before it
  printed on stdout, line for line (trailing whitespace aside; ``…`` in a shown line stands for
  any text: a port, a hash, a wall time), so a shown output never drifts from a real run.

Run one guide: ``.venv/bin/pytest tests/docs/test_docs_examples.py -k mobility``.
"""

from __future__ import annotations

import contextlib
import gc
import io
import os
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
LINKED = ("terrain", "models", "bridge", "experiments", "unreal_plugin")
PYTHON = {"python", "py", "python3"}
BASH = {"bash", "sh", "shell"}
OPEN = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`]*)$")
BLOCK_TIMEOUT_S = 120
ANY = "…"
"""In a ```text output block: stands for any text (ports, hashes, wall times)."""


@dataclass(frozen=True)
class Block:
    """One fenced block of a page: its first code line (1-based), language, info words, code."""

    line: int
    lang: str
    words: tuple[str, ...]
    code: str

    @property
    def file(self) -> str | None:
        """The ``file=NAME`` target, if the fence names one."""
        return next((w[5:] for w in self.words if w.startswith("file=")), None)

    @property
    def checks_output(self) -> bool:
        """A ```text output block: the previous run block's stdout must equal it."""
        return self.lang == "text" and "output" in self.words

    @property
    def runs(self) -> bool:
        return "norun" not in self.words and self.file is None and self.lang in PYTHON | BASH


def blocks(text: str) -> list[Block]:
    """The fenced blocks of a Markdown text (CommonMark fences, indented ones in lists too)."""
    out: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = OPEN.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = len(m["indent"]), m["fence"]
        words = tuple(w.lstrip(".") for w in re.split(r"[\s{}]+", m["info"]) if w.strip(".{}"))
        close = re.compile(rf"^ *{re.escape(fence[0])}{{{len(fence)},}}\s*$")
        body: list[str] = []
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            body.append(lines[j][indent:] if lines[j][:indent].strip() == "" else lines[j])
            j += 1
        lang = words[0].lower() if words else ""
        out.append(Block(i + 2, lang, words[1:], "\n".join(body) + "\n"))
        i = j + 1
    return out


def shown_output_mismatch(shown: str, real: str) -> str | None:
    """Why the ```text output ``shown`` is not the ``real`` output (None: it is).

    Lines are compared after stripping trailing blanks; ``…`` in a shown line matches any text.
    """
    want = [ln.rstrip() for ln in shown.strip("\n").splitlines()]
    got = [ln.rstrip() for ln in real.strip("\n").splitlines()]
    for i, (w, g) in enumerate(zip(want, got, strict=False)):
        pattern = ".*".join(re.escape(part) for part in w.split(ANY))
        if not re.fullmatch(pattern, g):
            return f"line {i + 1}: shown {w!r}, real {g!r}"
    if len(want) != len(got):
        return f"{len(want)} lines shown, {len(got)} real:\n" + "\n".join(got)
    return None


def pages() -> list[Path]:
    """Docs pages with at least one block that runs or writes a file."""
    return [
        p
        for p in sorted(DOCS.rglob("*.md"))
        if any(b.runs or b.file for b in blocks(p.read_text(encoding="utf-8")))
    ]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MUJOCO_GL", "disable")
    env["MPLBACKEND"] = "Agg"
    return env


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (the bash blocks' commands)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_page(page: Path, workdir: Path) -> list[tuple[int, str, float, float]]:
    """Run a page's blocks in ``workdir``; returns (line, language, wall s, CPU s) per block.

    Raises:
        AssertionError: a block failed, naming the page and line, with its error output.
    """
    for name in LINKED:
        (workdir / name).symlink_to(ROOT / name, target_is_directory=True)
    # Guides written for a checkout call `.venv/bin/mjtestbed`: the same venv as this test's.
    (workdir / ".venv").symlink_to(Path(sys.prefix), target_is_directory=True)
    rel = page.relative_to(ROOT)
    namespace: dict[str, object] = {"__name__": "__docs__"}
    env = _env()
    timings = []
    old_cwd, old_environ = Path.cwd(), dict(os.environ)
    os.chdir(workdir)
    # Python blocks start processes too (a SUT command, a CLI): the same PATH as bash blocks.
    os.environ.update({k: env[k] for k in ("PATH", "MUJOCO_GL", "MPLBACKEND")})
    printed: tuple[int, str] | None = None  # the last run block's line and stdout
    try:
        page_blocks = blocks(page.read_text(encoding="utf-8"))
        for i, b in enumerate(page_blocks):
            shown_next = i + 1 < len(page_blocks) and page_blocks[i + 1].checks_output
            if b.checks_output:
                assert printed is not None, f"{rel}:{b.line}: a text output block follows no run"
                why = shown_output_mismatch(b.code, printed[1])
                assert why is None, (
                    f"{rel}:{b.line}: the shown output is not what the block at line "
                    f"{printed[0]} printed: {why}"
                )
                continue
            if b.file:
                (workdir / b.file).parent.mkdir(parents=True, exist_ok=True)
                (workdir / b.file).write_text(b.code, encoding="utf-8")
                continue
            if not b.runs:
                continue
            t0, c0 = time.perf_counter(), _cpu_s()
            if b.lang in PYTHON:
                # Padding puts the block's lines at their line numbers in the page's tracebacks.
                code = compile("\n" * (b.line - 1) + b.code, str(rel), "exec")
                out = io.StringIO()  # captured only when the page shows it
                with contextlib.redirect_stdout(out) if shown_next else contextlib.nullcontext():
                    exec(code, namespace)
                printed = (b.line, out.getvalue())
            else:
                try:
                    proc = subprocess.run(
                        ["bash", "-euo", "pipefail", "-c", b.code],
                        cwd=workdir,
                        env=env,
                        capture_output=True,
                        text=True,
                        timeout=BLOCK_TIMEOUT_S,
                        check=False,
                    )
                except subprocess.TimeoutExpired:
                    raise AssertionError(
                        f"{rel}:{b.line}: bash block ran over {BLOCK_TIMEOUT_S} s (docs blocks"
                        f" should take a few seconds: smaller runs, or `norun`)\n{b.code}"
                    ) from None
                if proc.returncode != 0:
                    raise AssertionError(
                        f"{rel}:{b.line}: bash block exited {proc.returncode}\n{b.code}"
                        f"--- stdout (tail) ---\n{proc.stdout[-3000:]}"
                        f"--- stderr (tail) ---\n{proc.stderr[-3000:]}"
                    )
                printed = (b.line, proc.stdout)
            timings.append((b.line, b.lang, time.perf_counter() - t0, _cpu_s() - c0))
    finally:
        os.chdir(old_cwd)
        os.environ.clear()
        os.environ.update(old_environ)
        # Collect the page's objects now, so an unclosed socket or file is this page's error.
        namespace.clear()
        gc.collect()
    return timings


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(DOCS)))
def test_docs_page_examples_run(page: Path, tmp_path: Path) -> None:
    timings = run_page(page, tmp_path)
    for line, lang, wall_s, cpu_s in timings:
        print(f"{page.relative_to(ROOT)}:{line} {lang} {wall_s:.2f} s wall, {cpu_s:.2f} s CPU")


def test_a_shown_output_must_match_the_real_one_line_for_line() -> None:
    real = "out/ep.rrd: verified, 256 manifests on timeline 'tick'\nweb viewer: http://h:4011/\n"
    assert (
        shown_output_mismatch(
            "out/ep.rrd: verified, 256 manifests on … 'tick'\nweb viewer: …\n", real
        )
        is None
    )
    why = shown_output_mismatch("out/ep.rrd: verified, 181 manifests on timeline 'tick'\n", real)
    assert why is not None and "181" in why and "256" in why
    assert "1 lines shown, 2 real" in shown_output_mismatch("out/ep.rrd: …\n", real)
