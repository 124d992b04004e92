"""What decides a task's result: its seed, non-default parameters and the results version.

A stored episode may be reused by ``--resume`` only when nothing that decides its result changed.
The whole params dict is too strict a test: a config field added with a default (which changes
no result) would refuse every older run folder. So the config dicts inside a task's params
(:data:`CONFIG_MODELS`: the episode config, Experiment A's terrain and physics check) are
compared by their *non-default* values: each is validated by today's model (a field it lacks
takes its default) and reduced to the leaves that differ from the model's defaults. Every other
param is compared as it is. :data:`RESULTS_VERSION` covers a code change that alters results
for the same parameters: a record of another version is refused. A DEM file (``terrain.file``)
counts as what it holds, its name and the SHA-256 of its bytes, not as its path: a run folder
resumes from another checkout or machine that holds the same DEM.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from mjtestbed.errors import format_validation_error

RESULTS_VERSION = 1
"""Version of the results the code computes from given parameters. Bump it in the commit that
changes what an episode returns for the same parameters and seed; records of an older version
are then refused by ``--resume`` (records written before versions were stored count as 1)."""


MODEL_VERSIONS: dict[str, int] = {"rendezvous": 2}
"""Results versions of the episodes of one resupply model, beside :data:`RESULTS_VERSION`: bump
one in the commit that changes what those episodes alone return (2: requests wait for the
logistics planner's turn at the next tick's commands). A record of such an episode stores its
version (``model_versions``; none stored: version 1), and a record of another is refused."""


def model_versions(params: dict[str, Any]) -> dict[str, int]:
    """The :data:`MODEL_VERSIONS` entry that decides the episode of ``params`` ({} for none)."""
    for key in ("episode", "config"):
        episode = params.get(key)
        if isinstance(episode, dict):
            model = (episode.get("resupply") or {}).get("model")
            if model in MODEL_VERSIONS:
                return {model: MODEL_VERSIONS[model]}
    return {}


def _episode_model() -> type[BaseModel]:
    from mjtestbed.kernel.config import EpisodeConfig

    return EpisodeConfig


def _terrain_model() -> type[BaseModel]:
    from mjtestbed.experiments.config import TerrainSpec

    return TerrainSpec


def _check_model() -> type[BaseModel]:
    from mjtestbed.experiments.config import PhysicsCheckConfig

    return PhysicsCheckConfig


CONFIG_MODELS: dict[str, Callable[[], type[BaseModel]]] = {
    "episode": _episode_model,  # supply runs (B, sensitivity) and campaign cases
    "config": _episode_model,  # consistency and twin validation
    "terrain": _terrain_model,  # Experiment A's probes
    "check": _check_model,
}
"""Task param keys holding a config dict, and the model whose defaults reduce it."""


class StaleParams(ValueError):
    """Stored params that today's models no longer accept (a field was removed or renamed)."""


@functools.cache
def _defaults(key: str) -> dict[str, Any]:
    return CONFIG_MODELS[key]().model_validate({}).model_dump(mode="json")


def _non_default(value: Any, default: Any) -> Any:
    """The leaves of ``value`` that differ from ``default`` (a nested dict), or ``_SAME``."""
    if isinstance(value, dict) and isinstance(default, dict):
        out = {}
        for k, v in value.items():
            d = _non_default(v, default.get(k, _ABSENT))
            if d is not _SAME:
                out[k] = d
        return out if out else _SAME
    return _SAME if value == default else value


_SAME = object()
_ABSENT = object()


@functools.lru_cache(maxsize=256)
def _reduce(key: str, blob: str) -> str:
    model = CONFIG_MODELS[key]()
    try:
        full = model.model_validate(json.loads(blob)).model_dump(mode="json")
    except ValidationError as exc:
        raise StaleParams(f"{key}: {format_validation_error(exc, limit=1)}") from None
    reduced = _non_default(full, _defaults(key))
    return json.dumps({} if reduced is _SAME else reduced, sort_keys=True)


def deciding_params(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with each config dict of :data:`CONFIG_MODELS` reduced to its non-defaults
    (a DEM file by :func:`dem_identity`).

    Raises:
        StaleParams: a config dict that today's model refuses (a removed or renamed field).
    """
    out = dict(params)
    for key in CONFIG_MODELS:
        if isinstance(out.get(key), dict):
            reduced = json.loads(_reduce(key, json.dumps(out[key], sort_keys=True)))
            terrain = reduced.get("terrain") if key != "terrain" else reduced
            if isinstance(terrain, dict) and isinstance(terrain.get("file"), str):
                terrain["file"] = dem_identity(terrain["file"])
            out[key] = reduced
    return out


def dem_identity(path: str) -> str | dict[str, str]:
    """A DEM by what it holds: ``{"dem": name, "sha256": first 16 hex digits of its bytes}``;
    the path as given when no file is there (it cannot be told apart from another)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return path
    return {"dem": p.name, "sha256": _file_digest(str(p.resolve()), st.st_size, st.st_mtime_ns)}


@functools.lru_cache(maxsize=32)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    """SHA-256 (first 16 hex digits) of a file's bytes (cached while its size and time hold)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def fingerprint(params: dict[str, Any], seed: int) -> str:
    """SHA-256 (first 16 hex digits) of the deciding params, the seed and the results version."""
    what: dict[str, Any] = {
        "params": deciding_params(params),
        "seed": seed,
        "results_version": RESULTS_VERSION,
    }
    versions = model_versions(params)
    if versions:  # only where one applies: every other fingerprint stays what it was
        what["model_versions"] = versions
    blob = json.dumps(what, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def legacy_fingerprint(params: dict[str, Any], seed: int) -> str:
    """The fingerprint records carried before deciding params: the whole params and seed."""
    blob = json.dumps({"params": params, "seed": seed}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def differences(old: Any, new: Any, path: str = "") -> list[str]:
    """``"a.b: stored 0.4, now 0.6"`` for every leaf where two JSON values differ, sorted."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new)):
            sub = f"{path}.{k}" if path else str(k)
            if k not in old:
                out.append(f"{sub}: not stored, now {_short(new[k])}")
            elif k not in new:
                out.append(f"{sub}: stored {_short(old[k])}, now default")
            else:
                out += differences(old[k], new[k], sub)
        return out
    if old != new:
        return [f"{path or '<params>'}: stored {_short(old)}, now {_short(new)}"]
    return []


def first_difference(old: Any, new: Any) -> str | None:
    """The first of :func:`differences`, or None when the values are equal."""
    diffs = differences(old, new)
    return diffs[0] if diffs else None


def _short(v: Any, width: int = 40) -> str:
    s = json.dumps(v, sort_keys=True)
    return s if len(s) <= width else s[: width - 3] + "..."


def resume_mismatch(record: dict[str, Any], params: dict[str, Any], seed: int) -> str | None:
    """Why a stored record may not stand for the task ``(params, seed)``, or None when it may.

    A record matches when its seed and results version are the task's and its deciding params
    equal the task's. Records of today's format (whole-params fingerprint) match on that alone.
    """
    version = record.get("results_version", 1)
    if version != RESULTS_VERSION:
        return f"results version {version} stored, this code computes {RESULTS_VERSION}"
    for model, now in model_versions(params).items():
        was = record.get("model_versions", {}).get(model, 1)
        if was != now:
            return f"{model} results version {was} stored, this code computes {now}"
    fp = record.get("fingerprint")
    if fp is not None and fp in (fingerprint(params, seed), legacy_fingerprint(params, seed)):
        return None
    if record.get("seed") != seed:
        return f"seed: stored {record.get('seed')}, now {seed}"
    stored = record.get("params")
    if not isinstance(stored, dict):
        return "the record holds no params"
    try:
        old = deciding_params(stored)
    except StaleParams as exc:
        return f"stored params no longer valid ({exc})"
    return first_difference(old, deciding_params(params)) or None
