"""Case files (``DIR/cases/NNNN.toml``): one evaluated sample, self-contained and replayable.

A case holds the resolved episode config, the seed, the requirements and what the campaign
measured (robustness, outcome, signal digest). :func:`replay_case` runs it again through the
campaign's task function and compares: the same (config, seed) gives byte-identical signals,
so the robustness must match to the last bit.

The replay runs from the case's parameters: ``[overrides]`` is applied to the resolved episode
(a no-op for an untouched file), so an edited override is replayed and every changed field is
listed, and the replay is then never "identical". ``[params]`` only reports the values; a case
whose ``[params]`` no longer match its ``[overrides]`` (through ``[param_keys]``) is refused with
the parameter named.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from mjtestbed.campaigns.space import Requirement
from mjtestbed.errors import ConfigError
from mjtestbed.runtime.tomlio import toml_key, toml_value

HEADER = "# mjtestbed campaign case; replay: mjtestbed episode run --case {path} --record OUT.rrd\n"


def _table(name: str, data: Mapping[str, Any]) -> str:
    lines = [f"[{name}]"]
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in data.items() if v is not None]
    return "\n".join(lines) + "\n"


class CaseInfo(BaseModel):
    """What the campaign measured for the case."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    index: int = Field(ge=0, description="Evaluation index in the campaign (0-based).")
    seed: int = Field(ge=0, description="Episode seed.")
    space: str = Field(description="Scenario space name.")
    method: str = Field(description="Search method that proposed the case.")
    robustness: float = Field(description="Minimum robustness over the requirements.")
    outcome: str = Field(description="Episode outcome.")
    mode: str = Field(description="Failure mode (pass when no requirement is violated).")
    violated: str | None = Field(None, description="Violated requirement, if any.")
    clause: str | None = Field(None, description="Its violated top-level clause, if any.")
    signals_digest: str = Field(description="SHA-256 prefix of the per-tick signals.")
    engine: str = Field("auto", description="STL engine.")


class CaseFile(BaseModel):
    """A parsed case file."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    case: CaseInfo
    params: dict[str, Any] = Field(description="Named parameter values.")
    overrides: dict[str, Any] = Field(description="Dotted-key overrides of the sample.")
    requirements: tuple[Requirement, ...] = Field(min_length=1)
    episode: dict[str, Any] = Field(description="Resolved episode config.")
    sut_link: dict[str, Any] | None = Field(None, description="External SUT link, if any.")
    param_keys: dict[str, str] | None = Field(
        None, description="The episode-config key each parameter sets (absent in older cases)."
    )

    def task_params(self) -> dict[str, Any]:
        """The params of the campaign's task function for this case."""
        out: dict[str, Any] = {
            "episode": self.episode,
            "params": self.params,
            "requirements": [r.model_dump() for r in self.requirements],
            "engine": self.case.engine,
        }
        if self.sut_link is not None:
            out["sut_link"] = self.sut_link
        return out


def write_case(
    path: Path,
    info: Mapping[str, Any],
    params: Mapping[str, Any],
    overrides: Mapping[str, Any],
    task_params: Mapping[str, Any],
    param_keys: Mapping[str, str] | None = None,
) -> None:
    """Write one case file (``info``: the :class:`CaseInfo` fields; ``param_keys``: the
    dotted key each parameter sets)."""
    CaseInfo.model_validate(dict(info))
    text = HEADER.format(path=path.as_posix())
    text += _table("case", info) + "\n" + _table("params", params) + "\n"
    if param_keys:
        text += _table("param_keys", param_keys) + "\n"
    text += _table("overrides", overrides) + "\n"
    for r in task_params["requirements"]:
        text += (
            "[[requirements]]\n"
            + "\n".join(f"{k} = {toml_value(r[k])}" for k in ("name", "formula"))
            + "\n\n"
        )
    if task_params.get("sut_link") is not None:
        text += _table("sut_link", task_params["sut_link"]) + "\n"
    episode = json.dumps(task_params["episode"], indent=2, sort_keys=True)
    quoted = f"'''\n{episode}\n'''" if "'''" not in episode else json.dumps(episode)
    text += "[episode_json]\n# the resolved episode config (JSON: TOML has no null)\n"
    text += f"config = {quoted}\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def load_case(path: str | Path) -> CaseFile:
    """Read and validate a case file.

    Raises:
        ConfigError: a missing file, bad TOML or a bad field, naming it.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"case file {str(p)!r} does not exist")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
        raw = data.pop("episode_json", {}).get("config")
        data["episode"] = json.loads(raw) if isinstance(raw, str) else raw
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"case file {p} is not valid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"case file {p}: episode_json.config is not valid JSON: {exc}") from None
    try:
        case = CaseFile.model_validate(data)
    except ValidationError as exc:
        from mjtestbed.icd import format_validation_error

        raise ConfigError(f"case file {p}: {format_validation_error(exc)}") from None
    for name, key in (case.param_keys or {}).items():
        have, want = case.params.get(name, _MISSING), case.overrides.get(key, _MISSING)
        if have != want:
            raise ConfigError(
                f"case file {p}: [params] {name}={have!r} does not match [overrides] "
                f"{key!r}={want!r}; edit [overrides] to replay other parameters (the replay "
                "applies them), and keep [params] equal"
            )
    return case


_MISSING = "<missing>"


def replay_case(path: str | Path, *, record: str | Path | None = None) -> dict[str, Any]:
    """Run a case file again and compare with what the campaign measured.

    Returns:
        The task result plus ``"replay": {"identical", "differences", "expected"}``.
    """
    from mjtestbed.campaigns.evaluate import run_case
    from mjtestbed.campaigns.space import episode_dict
    from mjtestbed.experiments.fingerprint import differences

    case = load_case(path)
    params = case.task_params()
    params["episode"] = episode_dict(case.episode, case.overrides)
    # Both sides through today's model: a field added since the case was written (its
    # default on both) is not an edit.
    edited = differences(episode_dict(case.episode, {}), params["episode"])
    result = run_case(params, case.case.seed, record=record)
    expected = case.case
    diffs = [f"edited: episode.{d}" for d in edited]
    for name in ("robustness", "outcome", "signals_digest"):
        want, got = getattr(expected, name), result[name]
        same = want == got or (
            isinstance(want, float)
            and math.isnan(want)
            and isinstance(got, float)
            and math.isnan(got)
        )
        if not same:
            diffs.append(f"{name}: campaign {want!r}, replay {got!r}")
    result["replay"] = {
        "identical": not diffs,
        "differences": diffs,
        "edited": edited,
        "expected": expected.model_dump(mode="json"),
    }
    return result


def replay_command(
    path: Path, *, record: Path | None, as_json: bool, others: Mapping[str, Any]
) -> None:
    """``mjtestbed episode run --case FILE``: replay, print, exit 1 when the replay differs.

    Args:
        path: the case file.
        record: rerun recording path, or None.
        as_json: print one JSON object.
        others: the command's other episode options; any that is set is refused, since the
            case fixes the episode.
    """
    import sys

    import typer
    from rich.console import Console

    given = [k for k, v in others.items() if v]
    if given:
        raise ConfigError(f"--case fixes the whole episode; drop --{given[0].replace('_', '-')}")
    from mjtestbed.sut.remote import close_worker_suts

    try:
        res = replay_case(path, record=record)
    finally:
        close_worker_suts()  # an external SUT the case's sut_link launched
    rep = res["replay"]
    if as_json:
        out = {k: v for k, v in res.items() if k != "summary"}
        out["summary"] = res["summary"]
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        con = Console()
        con.print(
            f"case {path}: outcome {res['outcome']}, robustness {res['robustness']!r}"
            + (f", violated {res['violated']}" if res["violated"] else "")
            + f", mode: {res['mode']}"
        )
        if rep["identical"]:
            con.print("replay identical to the campaign (outcome, robustness, signals)")
        if record is not None:
            con.print(f"recording: {record}  (replay: mjtestbed replay {record})")
    if not rep["identical"]:
        err = Console(stderr=True, soft_wrap=True)
        if rep["edited"]:
            err.print(
                "[yellow]case edited:[/] [overrides] differ from the stored episode ("
                + "; ".join(rep["edited"])
                + "); replayed from the edited parameters, so it is not the campaign's case",
                highlight=False,
            )
        measured = [d for d in rep["differences"] if not d.startswith("edited: ")]
        why = (
            ""
            if rep["edited"]
            else " (same case, other code? the campaign's campaign.json names the git commit "
            "that ran it)"
        )
        err.print(
            "[red]replay differs:[/] " + ("; ".join(measured) or "only by the edit") + why,
            highlight=False,
        )
        raise typer.Exit(1)
