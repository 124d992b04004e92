"""``mjtestbed icd``: export the ICD's JSON Schemas and examples; validate message files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    Message,
    example_messages,
    json_schemas,
    message_type_of,
    parse_message,
    schema_text,
)

_CHECK_HELP = "Fail (exit 2) if the files differ from the models; write nothing."

app = typer.Typer(
    help="Interface Control Document: JSON Schemas, examples, validation.", no_args_is_help=True
)


def _write_or_check(files: dict[str, str], out_dir: Path, check: bool) -> None:
    if check:
        stale = []
        for name, text in files.items():
            path = out_dir / name
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(name)
        if stale:
            raise IcdError(
                f"{out_dir}: {', '.join(stale)} differ from the models; "
                f"run `mjtestbed icd export {out_dir}` and commit the result"
            )
        typer.echo(f"{out_dir}: {len(files)} files match the models")
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (out_dir / name).write_text(text, encoding="utf-8")
    typer.echo(f"wrote {len(files)} files to {out_dir}")


@app.command("export")
def export(
    out_dir: Annotated[Path, typer.Argument(help="Folder for *.schema.json.")] = Path(
        "bridge/schemas"
    ),
    check: Annotated[bool, typer.Option("--check", help=_CHECK_HELP)] = False,
) -> None:
    """Write one JSON Schema (draft 2020-12) per message type, generated from the models."""
    files = {name: schema_text(schema) for name, schema in json_schemas().items()}
    _write_or_check(files, out_dir, check)


@app.command("examples")
def examples(
    out_dir: Annotated[Path, typer.Argument(help="Folder for example *.json.")] = Path(
        "bridge/examples"
    ),
    check: Annotated[bool, typer.Option("--check", help=_CHECK_HELP)] = False,
) -> None:
    """Write one valid example per message type (and a 100-entity manifest)."""
    files = {}
    for stem, msg in example_messages().items():
        obj = json.loads(msg.to_json_bytes())
        files[f"{stem}.json"] = json.dumps(obj, indent=2, ensure_ascii=False) + "\n"
    _write_or_check(files, out_dir, check)


@app.command("validate")
def validate(
    files: Annotated[
        list[Path], typer.Argument(help="JSON files (one message each) or .jsonl (one a line).")
    ],
    message_type: Annotated[
        str,
        typer.Option(
            "--type",
            "-t",
            help="manifest | telemetry | command | event (default: from the file name).",
        ),
    ] = "",
) -> None:
    """Validate message files against the ICD; exit 2 naming the field and rule on failure.

    A ``.jsonl`` file (for example the output of ``mjtestbed listen --json``) holds one message
    per line; every line is checked.
    """
    for path in files:
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise IcdError(f"{path}: cannot read ({exc.strerror})") from None
        cls = message_type_of(message_type or path.stem)
        if path.suffix != ".jsonl":
            msg = _parse_one(cls, data, str(path))
            wire = len(msg.to_json_bytes())
            typer.echo(f"{path}: valid {cls.__name__} ({wire:,} bytes on the wire)")
            continue
        n = 0
        for lineno, line in enumerate(data.splitlines(), start=1):
            if line.strip():
                _parse_one(cls, line, f"{path}:{lineno}")
                n += 1
        if n == 0:
            raise IcdError(f"{path}: no messages (empty .jsonl file)")
        typer.echo(f"{path}: {n} valid {cls.__name__} message(s)")


def _parse_one(cls: type[Message], data: bytes, where: str) -> Message:
    try:
        return parse_message(cls, data)
    except IcdError as exc:
        raise IcdError(f"{where}: {exc}") from None


def register(root: typer.Typer) -> None:
    """Attach ``mjtestbed icd ...`` and ``mjtestbed listen`` to the root app."""
    from mjtestbed.cli.listen import listen

    root.add_typer(app, name="icd")
    root.command("listen")(listen)
