"""MkDocs hooks: pages made from the repository's own sources at build time.

- ``<!-- include PATH -->`` in a page is replaced by the repository file PATH (``bridge/README.md``,
  ``experiments/results/README.md``, ``README.md``), so the site shows those files, not copies.
- ``<!-- cli-reference -->`` becomes the reference of every ``mjtestbed`` command, generated from
  the Typer app (its help texts, arguments, options and defaults).
- ``<!-- exit-codes -->`` becomes the table of the command's exit statuses,
  ``mjtestbed.runtime.resources.EXIT_CODES``.
- ``<!-- layers -->`` becomes the table of import layers that ``tests/test_layers.py`` enforces
  (its ``LAYERS`` list and comments), each group linked to its folder or module.
- ``<!-- icd-schemas -->`` becomes one section per JSON Schema in ``bridge/schemas/`` with the
  matching example from ``bridge/examples/``.
- The docs-test words of a fence's info string (``norun``, ``output``, ``file=NAME``; see
  ``tests/docs/test_docs_examples.py``) are dropped for rendering; ``file=NAME`` becomes the
  block's title.
- Relative links that leave ``docs/`` are rewritten: to the page that shows that file (the ICD,
  results, home) or to a copy of the file in the site under ``repo/`` (figures, tables, TOML). A
  link to a file that does not exist is left as it is, so ``mkdocs build --strict`` fails on it.
"""

from __future__ import annotations

import json
import os
import posixpath
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
REPO_PREFIX = "repo/"
# Repository files that a docs page shows whole: links to them go to that page.
SHOWN_BY = {
    "README.md": "index.md",
    "bridge/README.md": "icd.md",
    "experiments/results/README.md": "results.md",
}
INCLUDE = re.compile(r"^<!-- include (?P<path>\S+) -->$", re.M)
LINK = re.compile(r"(?P<bang>!?)\[(?P<text>(?:[^\[\]]|\[[^\]]*\])*)\]\((?P<target>[^)\s]+)\)")
FENCE_INFO = re.compile(r"^(?P<lead> *(?:`{3,}|~{3,}) *)(?P<lang>[\w+-]+)(?P<rest>[^`\n]*)$", re.M)

_needed: set[str] = set()


def _origin(src_uri: str) -> str:
    """The repository path a site page was made from."""
    if src_uri.startswith(REPO_PREFIX):
        return src_uri[len(REPO_PREFIX) :]
    return f"docs/{src_uri}"


def _site_uri(repo_path: str) -> str | None:
    """Where a repository file lives in the site (docs src_uri), or None if it does not exist."""
    if repo_path in SHOWN_BY:
        return SHOWN_BY[repo_path]
    if repo_path.startswith("docs/"):
        return repo_path[len("docs/") :] if (ROOT / repo_path).is_file() else None
    if (ROOT / repo_path).is_file():
        return REPO_PREFIX + repo_path
    return None


def _outside_fences(text: str, fn) -> str:
    """Apply ``fn`` to the parts of a Markdown text that are not fenced code."""
    parts = re.split(r"(^ *(?:```|~~~).*?^ *(?:```|~~~) *$)", text, flags=re.M | re.S)
    return "".join(p if i % 2 else fn(p) for i, p in enumerate(parts))


def rewrite_links(text: str, origin: str, page_uri: str) -> str:
    """Rewrite the relative links of ``text`` (written at repo path ``origin``) for ``page_uri``."""
    page_dir = posixpath.dirname(page_uri)

    def one(m: re.Match) -> str:
        target = m["target"]
        if re.match(r"^[a-z][a-z0-9+.-]*:|^#|^/", target):
            return m[0]
        path, _, anchor = target.partition("#")
        resolved = posixpath.normpath(posixpath.join(posixpath.dirname(origin), path))
        if resolved.startswith("../"):
            return m[0]
        uri = _site_uri(resolved)
        if uri is None:
            if (ROOT / resolved).is_dir() and not m["bang"]:
                readme = f"{resolved}/README.md"
                uri = _site_uri(readme) if (ROOT / readme).is_file() else None
                if uri is None:  # a folder: name it, the site cannot browse it
                    return f"{m['text']} (`{resolved}/`)"
            else:
                return m[0]  # broken: strict mode reports it
        if uri.startswith(REPO_PREFIX):
            _needed.add(resolved)
        new = posixpath.relpath(uri, page_dir or ".")
        return f"{m['bang']}[{m['text']}]({new}{'#' + anchor if anchor else ''})"

    return _outside_fences(text, lambda part: LINK.sub(one, part))


def _fence_info(m: re.Match) -> str:
    words = m["rest"].split()
    title = next((w[5:] for w in words if w.startswith("file=")), None)
    kept = [w for w in words if w not in ("norun", "output") and not w.startswith("file=")]
    if title:
        kept.append(f'title="{title}"')
    return f"{m['lead']}{m['lang']}{' ' + ' '.join(kept) if kept else ''}"


def expand(markdown: str, src_uri: str) -> str:
    """The page's Markdown with includes, generated sections and rewritten links."""
    markdown = FENCE_INFO.sub(_fence_info, markdown)
    origin = _origin(src_uri)
    out: list[str] = []
    pos = 0
    for m in INCLUDE.finditer(markdown):
        out.append(rewrite_links(markdown[pos : m.start()], origin, src_uri))
        path = m["path"]
        text = (ROOT / path).read_text(encoding="utf-8")
        out.append(rewrite_links(text, path, src_uri))
        pos = m.end()
    out.append(rewrite_links(markdown[pos:], origin, src_uri))
    text = "".join(out)
    if "<!-- cli-reference -->" in text:
        text = text.replace("<!-- cli-reference -->", cli_reference())
    if "<!-- exit-codes -->" in text:
        text = text.replace("<!-- exit-codes -->", exit_codes_table())
    if "<!-- layers -->" in text:
        text = text.replace("<!-- layers -->", layers_table())
    if "<!-- icd-schemas -->" in text:
        text = text.replace("<!-- icd-schemas -->", icd_schemas())
    return text


# -- CLI reference from the Typer app ---------------------------------------------------------


def _cell(s: object) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ").strip()


def _param_type(p, ctx) -> str:
    """The type a reader types (``<int range>`` becomes ``int range``); ``flag`` for flags."""
    if getattr(p, "is_flag", False):
        return "flag"
    shown = p.display_type(ctx) if callable(getattr(p, "display_type", None)) else ""
    if not shown and getattr(p, "type", None) is not None:
        shown = p.type.name
    return re.sub(r"\x1b\[[0-9;]*m", "", str(shown)).strip("<>") or "text"


def _command_md(cmd, path: list[str], ctx, level: int) -> list[str]:
    """One command's section, then its subcommands' (Typer vendors click: duck-typed)."""
    lines = [f"{'#' * level} {' '.join(path)}", ""]
    help_text = (cmd.help or "").strip()
    if help_text:
        lines += [help_text.replace("\b\n", ""), ""]
    usage = " ".join(cmd.collect_usage_pieces(ctx))
    lines += ["```text", f"{' '.join(path)} {usage}".rstrip(), "```", ""]
    example = (cmd.epilog or "").strip()  # "Example: mjtestbed ...", as --help ends
    if example.startswith("Example: "):
        lines += [f"Example: `{example.removeprefix('Example: ')}`", ""]
    elif example:
        lines += [example, ""]
    rows = []
    for p in cmd.params:
        if getattr(p, "hidden", False):
            continue
        if p.param_type_name == "argument":
            name = f"`{(p.metavar or p.name).upper()}`"
        else:
            flags = ", ".join(p.opts)
            if p.secondary_opts:
                flags += " / " + ", ".join(p.secondary_opts)
            name = f"`{flags}`"
        default = p.default
        if p.required:
            default_s = "required"
        elif callable(default) or default is None or default in ((), []):
            default_s = ""
        else:
            default_s = f"`{default}`"
        help_s = getattr(p, "help", None) or ""
        rows.append(
            f"| {name} | {_cell(_param_type(p, ctx))} | {_cell(default_s)} | {_cell(help_s)} |"
        )
    if rows:
        lines += ["| argument / option | type | default | description |", "|---|---|---|---|"]
        lines += [*rows, ""]
    if hasattr(cmd, "list_commands"):
        for name in cmd.list_commands(ctx):
            sub = cmd.get_command(ctx, name)
            if sub is None or getattr(sub, "hidden", False):
                continue
            sub_ctx = sub.context_class(sub, info_name=name, parent=ctx)
            lines += _command_md(sub, [*path, name], sub_ctx, min(level + 1, 4))
    return lines


def cli_reference() -> str:
    """Markdown for every command of the ``mjtestbed`` Typer app."""
    import typer

    from mjtestbed.cli import app

    root = typer.main.get_command(app)
    ctx = root.context_class(root, info_name="mjtestbed")
    return "\n".join(_command_md(root, ["mjtestbed"], ctx, 2))


def exit_codes_table() -> str:
    """Markdown table of every exit status of ``mjtestbed`` (``resources.EXIT_CODES``)."""
    from mjtestbed.runtime.resources import EXIT_CODES

    rows = [f"| {code} | {_cell(meaning)} |" for code, meaning in sorted(EXIT_CODES.items())]
    return "\n".join(["| status | meaning |", "|---|---|", *rows])


# -- import layers from tests/test_layers.py ----------------------------------------------------


def layers_table() -> str:
    """The import layers, lowest first, as ``tests/test_layers.py`` declares and enforces them."""
    text = (ROOT / "tests/test_layers.py").read_text(encoding="utf-8")
    block = text[text.index("LAYERS:") : text.index("\n]\n", text.index("LAYERS:"))]
    rows, comment = [], []
    for line in block.splitlines()[1:]:
        line = line.strip()
        if line.startswith("#"):
            comment.append(line.lstrip("# "))
            continue
        m = re.match(r'\("([^"]+)",\s*\(([^)]*)\)\),?', line)
        if not m:
            continue
        groups = re.findall(r'"([^"]+)"', m[2])
        cells = []
        for g in groups:
            if (ROOT / "mjtestbed" / g).is_dir():
                cells.append(f"`mjtestbed/{g}/`")
            elif (ROOT / "mjtestbed" / f"{g}.py").is_file():
                cells.append(f"`mjtestbed/{g}.py`")
        rows.append((m[1], ", ".join(cells), " ".join(comment)))
        comment = []
    lines = ["| layer (lowest first) | folders and modules | what it holds |", "|---|---|---|"]
    lines += [f"| {name} | {cells} | {_cell(desc)} |" for name, cells, desc in rows]
    return "\n".join(lines) + "\n"


# -- ICD schemas ------------------------------------------------------------------------------


def icd_schemas() -> str:
    """One section per message schema, with its shipped example."""
    lines: list[str] = []
    examples = {p.stem: p for p in sorted((ROOT / "bridge/examples").glob("*.json"))}
    for schema_path in sorted((ROOT / "bridge/schemas").glob("*.schema.json")):
        schema = json.loads(schema_path.read_text(encoding="utf-8"))
        name = schema_path.name.removesuffix(".schema.json")
        lines += [f"### {name}", ""]
        if schema.get("description"):
            lines += [schema["description"].strip(), ""]
        props = schema.get("properties", {})
        required = set(schema.get("required", []))
        if props:
            lines += ["| field | type | required | description |", "|---|---|---|---|"]
            for field, spec in props.items():
                kind = spec.get("type") or spec.get("$ref", "").rsplit("/", 1)[-1]
                if not kind and "anyOf" in spec:
                    kind = " or ".join(
                        s.get("type") or s.get("$ref", "").rsplit("/", 1)[-1] for s in spec["anyOf"]
                    )
                req = "yes" if field in required else ""
                desc = spec.get("description", "")
                lines.append(f"| `{field}` | {_cell(kind)} | {req} | {_cell(desc)} |")
            lines.append("")
        lines += [
            f'??? note "{schema_path.name}"',
            "    ```json",
            *("    " + ln for ln in json.dumps(schema, indent=2).splitlines()),
            "    ```",
            "",
        ]
        example = _example_for(name, examples)
        if example is not None:
            lines += [
                f'??? example "{example.name}"',
                "    ```json",
                *("    " + ln for ln in example.read_text(encoding="utf-8").strip().splitlines()),
                "    ```",
                "",
            ]
    return "\n".join(lines)


def _example_for(name: str, examples: dict[str, Path]) -> Path | None:
    snake = re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()
    if snake in examples:
        return examples[snake]
    for stem, path in examples.items():
        if stem.startswith(snake):
            return path
    return None


# -- MkDocs events ----------------------------------------------------------------------------


def on_files(files, config):
    """Add the repository files that pages link to (figures, tables, configs) under ``repo/``."""
    from mkdocs.structure.files import File, InclusionLevel

    _needed.clear()
    seen: set[str] = set()
    queue = [f.src_uri for f in files if f.src_uri.endswith(".md")]
    while queue:
        uri = queue.pop()
        if uri in seen:
            continue
        seen.add(uri)
        path = ROOT / _origin(uri)
        before = set(_needed)
        expand(path.read_text(encoding="utf-8"), uri)
        for repo_path in _needed - before:
            if repo_path.endswith(".md"):
                queue.append(REPO_PREFIX + repo_path)
    for repo_path in sorted(_needed):
        uri = REPO_PREFIX + repo_path
        if files.get_file_from_path(uri) is None:
            # Shown through links only: not in the nav, and not an "omitted" page either.
            files.append(
                File.generated(
                    config,
                    uri,
                    abs_src_path=os.fspath(ROOT / repo_path),
                    inclusion=InclusionLevel.NOT_IN_NAV,
                )
            )
    return files


def on_page_markdown(markdown, page, config, files):
    return expand(markdown, page.file.src_uri)
