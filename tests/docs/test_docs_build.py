"""The docs site builds strict, and its generated pages hold what they are generated from."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from mjtestbed.cli import app

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    # --strict: a broken link or anchor, a page missing from the nav, a bad docstring fails.
    assert proc.returncode == 0, proc.stderr[-5000:]
    return out


def _command_paths(cmd, path: list[str], ctx) -> list[str]:
    paths = [" ".join(path)]
    if hasattr(cmd, "list_commands"):
        for name in cmd.list_commands(ctx):
            sub = cmd.get_command(ctx, name)
            paths += _command_paths(sub, [*path, name], sub.context_class(sub, parent=ctx))
    return paths


def test_cli_reference_lists_every_command(site: Path) -> None:
    root = typer.main.get_command(app)
    commands = _command_paths(root, ["mjtestbed"], root.context_class(root))
    html = (site / "cli/index.html").read_text(encoding="utf-8")
    ids = set(re.findall(r'<h[2-4] id="([^"]+)"', html))
    missing = [c for c in commands if c.replace(" ", "-") not in ids]
    assert len(commands) > 20 and not missing, missing


def test_icd_page_shows_every_schema_and_the_bridge_readme(site: Path) -> None:
    html = (site / "icd/index.html").read_text(encoding="utf-8")
    for schema in sorted((ROOT / "bridge/schemas").glob("*.schema.json")):
        assert schema.name in html, schema.name
    first_heading = re.search(r"^## (.+)$", (ROOT / "bridge/README.md").read_text(), re.M)[1]
    assert first_heading.split("(")[0].strip() in html


def test_pages_made_from_repository_files_keep_their_figures(site: Path) -> None:
    for page in ("index.html", "results/index.html"):
        html = (site / page).read_text(encoding="utf-8")
        figures = re.findall(r'<img[^>]+src="([^"]+\.png)"', html)
        assert figures, page
        for src in figures:
            assert (site / page).parent.joinpath(src).resolve().is_file(), (page, src)


def test_api_reference_renders_docstrings(site: Path) -> None:
    html = (site / "api/terrain/index.html").read_text(encoding="utf-8")
    assert 'id="mjtestbed.terrain.analysis.analyze"' in html
    assert "Slope field and mobility classes (paper section 4)." in html  # analyze's docstring


def _hooks():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "docs_hooks", ROOT / "docs/_hooks/mjtestbed_docs.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_links_out_of_docs_are_rewritten_and_broken_ones_kept_for_strict_to_fail() -> None:
    hooks = _hooks()
    text = "\n".join(
        [
            "[ICD](../bridge/README.md#versioning-policy)",
            "![fig](../experiments/results/b/fig3_endurance.png)",
            "[gone](../experiments/no_such_file.md) [guide](terrain.md)",
            "```text",
            "[code](../bridge/README.md)",
            "```",
        ]
    )
    out = hooks.rewrite_links(text, "docs/physics.md", "physics.md")
    assert "[ICD](icd.md#versioning-policy)" in out  # the page that shows bridge/README.md
    assert "![fig](repo/experiments/results/b/fig3_endurance.png)" in out  # copied into the site
    assert "[gone](../experiments/no_such_file.md)" in out  # left broken: --strict reports it
    assert "[guide](terrain.md)" in out
    assert "[code](../bridge/README.md)" in out  # code blocks are left alone
    assert "experiments/results/b/fig3_endurance.png" in hooks._needed


def test_cli_reference_lists_every_exit_status_from_exit_codes() -> None:
    from mjtestbed.runtime.resources import EXIT_CODES

    hooks = _hooks()
    for page in ("cli.md", "reliability.md"):
        text = hooks.expand((ROOT / "docs" / page).read_text(encoding="utf-8"), page)
        assert "<!-- exit-codes -->" not in text
        for code, meaning in EXIT_CODES.items():
            assert f"| {code} | {hooks._cell(meaning)} |" in text, (page, code)
