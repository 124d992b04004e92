"""``mjtestbed icd``: export the ICD's JSON Schemas and examples; validate message files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from mjtestbed.errors import IcdError
from mjtestbed.icd import (
    Event,
    Message,
    ScenarioManifest,
    SutCommand,
    TelemetryPacket,
    example_messages,
    message_type_of,
    parse_message,
    schema_text,
)
from mjtestbed.runtime.resources import prepare_output

_CHECK_HELP = "Fail (exit 2) if the files are missing or differ from the models; write nothing."

app = typer.Typer(
    help="Interface Control Document: JSON Schemas, examples, validation.", no_args_is_help=True
)


def _write_or_check(files: dict[str, str], out_dir: Path, check: bool, command: str) -> None:
    if check:
        if not out_dir.is_dir():
            raise IcdError(f"{out_dir}: folder not found (nothing to check)")
        missing = [name for name in files if not (out_dir / name).is_file()]
        stale = [
            name
            for name, text in files.items()
            if name not in missing and (out_dir / name).read_text(encoding="utf-8") != text
        ]
        if missing or stale:
            parts = [f"{', '.join(missing)} not found"] if missing else []
            parts += [f"{', '.join(stale)} differ from the models"] if stale else []
            raise IcdError(
                f"{out_dir}: {'; '.join(parts)}; "
                f"run `mjtestbed icd {command} {out_dir}` and commit the result"
            )
        typer.echo(f"{out_dir}: {len(files)} files match the models")
        return
    prepare_output(out_dir, flag="OUT_DIR", folder=True)
    for name, text in files.items():
        (out_dir / name).write_text(text, encoding="utf-8")
    typer.echo(f"wrote {len(files)} files to {out_dir}")


def _bridge(sub: str) -> Path:
    """The shipped ``bridge/<sub>`` folder (the checkout's, or the wheel's copy)."""
    from mjtestbed.paths import data_dir

    return data_dir("bridge") / sub


@app.command("export", epilog="Example: mjtestbed icd export out/schemas")
def export(
    out_dir: Annotated[
        Path | None,
        typer.Argument(help="Folder for *.schema.json (default: the shipped bridge/schemas)."),
    ] = None,
    check: Annotated[bool, typer.Option("--check", help=_CHECK_HELP)] = False,
) -> None:
    """Write one JSON Schema (draft 2020-12) per message type, generated from the models."""
    # Imported here: bridge pulls in the SUT wire and its planners (scipy, skimage), which every
    # other command would otherwise pay for at start-up.

    out_dir = _bridge("schemas") if out_dir is None else out_dir
    files = {name: schema_text(schema) for name, schema in bridge_schemas().items()}
    _write_or_check(files, out_dir, check, "export")


@app.command("examples", epilog="Example: mjtestbed icd examples out/examples")
def examples(
    out_dir: Annotated[
        Path | None,
        typer.Argument(help="Folder for example *.json (default: the shipped bridge/examples)."),
    ] = None,
    check: Annotated[bool, typer.Option("--check", help=_CHECK_HELP)] = False,
) -> None:
    """Write one valid example per message type (and a 100-entity manifest)."""
    out_dir = _bridge("examples") if out_dir is None else out_dir
    files = {}
    for stem, msg in example_messages().items():
        obj = json.loads(msg.to_json_bytes())
        files[f"{stem}.json"] = json.dumps(obj, indent=2, ensure_ascii=False) + "\n"
    _write_or_check(files, out_dir, check, "examples")


@app.command(
    "validate", epilog="Example: mjtestbed icd validate bridge/examples/scenario_manifest.json"
)
def validate(
    files: Annotated[
        list[Path], typer.Argument(help="JSON files (one message each) or .jsonl (one a line).")
    ],
    message_type: Annotated[
        str,
        typer.Option(
            "--type",
            "-t",
            help=(
                "manifest | telemetry | command | event (default: from the file name, "
                "else from the message's keys)."
            ),
        ),
    ] = "",
) -> None:
    """Validate message files against the ICD; exit 2 naming the field and rule on failure.

    The message type is ``--type``, else the file-name prefix (``manifest_*.json``,
    ``telemetry*.jsonl``, ...), else detected per message from its keys (``world_bounds`` or
    ``environment``: manifest; ``source``: telemetry; ``entity_id``: command; ``event_id``,
    ``topic`` or ``event_type``: event). A ``.jsonl`` file (for example the output of
    ``mjtestbed listen --json``) holds one message per line; every line is checked.
    """
    forced = message_type_of(message_type) if message_type else None
    for path in files:
        if path.is_dir():
            raise IcdError(f"{path}: is a directory; give message files (.json or .jsonl)")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise IcdError(f"{path}: cannot read ({exc.strerror})") from None
        cls = forced or _type_from_name(path.stem)
        if path.suffix != ".jsonl":
            msg = _parse_one(cls or _type_from_keys(data, str(path)), data, str(path))
            wire = len(msg.to_json_bytes())
            typer.echo(f"{path}: valid {type(msg).__name__} ({wire:,} bytes on the wire)")
            continue
        counts: dict[str, int] = {}
        for lineno, line in enumerate(data.splitlines(), start=1):
            if line.strip():
                where = f"{path}:{lineno}"
                msg = _parse_one(cls or _type_from_keys(line, where), line, where)
                counts[type(msg).__name__] = counts.get(type(msg).__name__, 0) + 1
        if not counts:
            raise IcdError(f"{path}: no messages (empty .jsonl file)")
        if len(counts) == 1:
            ((name, n),) = counts.items()
            typer.echo(f"{path}: {n} valid {name} message(s)")
        else:
            each = ", ".join(f"{n} {name}" for name, n in counts.items())
            typer.echo(f"{path}: {sum(counts.values())} valid messages ({each})")


_TYPE_HINT = "use --type manifest|telemetry|command|event"


def _type_from_name(stem: str) -> type[Message] | None:
    """The message class a file-name prefix names, or None."""
    try:
        return message_type_of(stem)
    except IcdError:
        return None


def _type_from_keys(data: bytes, where: str) -> type[Message]:
    """The message class whose own (non-header) fields the JSON object's keys name."""
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        raise IcdError(
            f"{where}: the file name names no message type and the content is not JSON; "
            f"{_TYPE_HINT}"
        ) from None
    if isinstance(obj, dict):
        header = set(Message.model_fields)
        scores = {
            cls: len((set(cls.model_fields) - header) & obj.keys())
            for cls in (ScenarioManifest, TelemetryPacket, SutCommand, Event)
        }
        best = max(scores.values())
        winners = [cls for cls, score in scores.items() if score == best]
        if best > 0 and len(winners) == 1:
            return winners[0]
    raise IcdError(
        f"{where}: cannot tell the message type from the file name or the keys; {_TYPE_HINT}"
    )


def _parse_one(cls: type[Message], data: bytes, where: str) -> Message:
    try:
        return parse_message(cls, data)
    except IcdError as exc:
        raise IcdError(f"{where}: {exc}") from None


def register(root: typer.Typer) -> None:
    """Attach ``mjtestbed icd ...`` and ``mjtestbed listen`` to the root app."""
    from mjtestbed.cli.listen import listen

    root.add_typer(app, name="icd")
    root.command("listen", epilog="Example: mjtestbed listen --port 3000 --duration 30")(listen)


def bridge_schemas() -> dict[str, dict[str, Any]]:
    """File name to JSON Schema of every message the testbed exchanges (``bridge/schemas``:
    the ICD's datagrams and the lockstep SUT frames, one file each)."""
    from mjtestbed.icd import json_schemas
    from mjtestbed.sut.wire import lockstep_schemas

    return {**json_schemas(), **lockstep_schemas()}
