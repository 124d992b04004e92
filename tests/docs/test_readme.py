"""The README is a landing page: small, and its tour is the one the docs run."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tour(path: Path) -> str:
    text = path.read_text(encoding="utf-8")
    m = re.search(r"<!-- tour -->\n```bash\n(.*?)```", text, re.S)
    assert m, f"{path.name} has no <!-- tour --> bash block"
    return m.group(1)


def test_readme_is_at_most_10_kb() -> None:
    assert (ROOT / "README.md").stat().st_size <= 10 * 1024


def test_readme_tour_is_the_tour_the_docs_run() -> None:
    # docs/getting-started.md's tour runs in tests/docs/test_docs_examples.py; the README shows
    # the same commands, so they cannot drift from the code either.
    assert _tour(ROOT / "README.md") == _tour(ROOT / "docs/getting-started.md")
