"""Resume fingerprints: what decides a result is compared, not the whole stored config.

``data/resume_b_episodes.jsonl`` holds the records that the code of 2026-12-24 wrote for
``data/resume_b.toml`` (two kinematic episodes). Every later version must resume them while
nothing that decides their results changes, and refuse them, naming the parameter, when
something does.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.b import run_b
from mjtestbed.experiments.config import load_experiment_config
from mjtestbed.experiments.fingerprint import (
    RESULTS_VERSION,
    deciding_params,
    first_difference,
    legacy_fingerprint,
    resume_mismatch,
)
from mjtestbed.experiments.runner import EPISODES_FILE, record_digest
from mjtestbed.kernel.config import EpisodeConfig

DATA = Path(__file__).parent / "data"
CONFIG = DATA / "resume_b.toml"
TODAY = DATA / "resume_b_episodes.jsonl"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "disable"},
        cwd=cwd,
        timeout=240,
        check=False,
    )


def _stored_run(tmp_path: Path, records: list[dict] | None = None) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    if records is None:
        shutil.copy(TODAY, out / EPISODES_FILE)
    else:
        text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in records)
        (out / EPISODES_FILE).write_text(text)
    return out


def _today() -> list[dict]:
    return [json.loads(ln) for ln in TODAY.read_text().splitlines()]


def test_a_run_stored_in_todays_format_resumes_without_rerunning(tmp_path):
    out = _stored_run(tmp_path)
    before = (out / EPISODES_FILE).read_bytes()
    p = _cli(
        "experiment", "b", "--config", str(CONFIG), "--out", str(out), "--resume", "--json",
        "--workers", "1", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert (out / EPISODES_FILE).read_bytes() == before  # nothing ran again
    res = json.loads(p.stdout)
    stored = {r["key"]: r["result"] for r in _today()}
    assert res["permissive"]["runs"] == res["contested"]["runs"] == 1
    assert res["contested"]["completed"] == int(stored["contested/0000"]["outcome"] == "COMPLETED")


def _without(d: dict, key: str) -> dict:
    return {k: v for k, v in d.items() if k != key}


def test_a_run_stored_before_a_new_default_field_resumes(tmp_path):
    """A record written before a config field existed lacks it; the field takes its default,
    which decides nothing, so the record stands."""
    defaults = EpisodeConfig.model_validate({}).model_dump(mode="json")
    records = _today()
    episode = records[0]["params"]["episode"]
    field = next(k for k in sorted(episode) if isinstance(defaults.get(k), dict)
                 and episode[k] == defaults[k])  # fmt: skip
    older = []
    for r in records:
        params = {**r["params"], "episode": _without(r["params"]["episode"], field)}
        rec = {**r, "params": params, "fingerprint": legacy_fingerprint(params, r["seed"])}
        older.append({**rec, "digest": record_digest(rec)})
    out = _stored_run(tmp_path, older)
    before = (out / EPISODES_FILE).read_bytes()
    cfg = load_experiment_config("b", CONFIG)
    res = run_b(cfg, out_dir=out, resume=True, workers=1, progress=False)
    assert (out / EPISODES_FILE).read_bytes() == before
    assert [e["outcome"] for e in res["_episodes"]] == [r["result"]["outcome"] for r in records]


def test_a_changed_deciding_parameter_is_refused_naming_it(tmp_path):
    out = _stored_run(tmp_path)
    changed = tmp_path / "b.toml"
    changed.write_text(
        CONFIG.read_text().replace("interdiction_rate = 0.4", "interdiction_rate = 0.5")
    )
    p = _cli(
        "experiment", "b", "--config", str(changed), "--out", str(out), "--resume",
        "--workers", "1", "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), p.stderr
    assert "episode 'contested/0000' was run with other params or seed" in lines[0]
    assert "episode.logistics.interdiction_rate: stored 0.4, now 0.5" in lines[0]


def test_a_record_of_another_results_version_is_refused():
    rec = _today()[0]
    params, seed = rec["params"], rec["seed"]
    assert resume_mismatch(rec, params, seed) is None
    # refused even when the fingerprint of today's format still matches
    newer = {**rec, "results_version": RESULTS_VERSION + 1}
    why = resume_mismatch(newer, params, seed)
    assert (
        why == f"results version {RESULTS_VERSION + 1} stored, this code computes {RESULTS_VERSION}"
    )
    assert resume_mismatch({**rec, "fingerprint": None}, params, seed + 1) == (
        f"seed: stored {seed}, now {seed + 1}"
    )


def test_deciding_params_keep_only_what_differs_from_the_defaults():
    defaults = EpisodeConfig.model_validate({}).model_dump(mode="json")
    tweaked = {**defaults, "mission": {**defaults["mission"], "max_ticks": 77}}
    assert deciding_params({"episode": tweaked, "run": 3}) == {
        "episode": {"mission": {"max_ticks": 77}},
        "run": 3,
    }
    assert deciding_params({"episode": defaults})["episode"] == {}
    # a field the model no longer has: refused with its name, not a traceback
    rec = {**_today()[0], "fingerprint": None}
    rec["params"] = {**rec["params"], "episode": {**rec["params"]["episode"], "warp_drive": 1}}
    why = resume_mismatch(rec, _today()[0]["params"], rec["seed"])
    assert why is not None and "warp_drive" in why


@pytest.mark.parametrize(
    ("old", "new", "diff"),
    [
        ({"a": {"b": 1}}, {"a": {"b": 1}}, None),
        ({"a": {"b": 1}}, {"a": {"b": 2}}, "a.b: stored 1, now 2"),
        ({"a": {}}, {"a": {"c": "x"}}, 'a.c: not stored, now "x"'),
        ({"a": {"c": 1.5}}, {"a": {}}, "a.c: stored 1.5, now default"),
    ],
)
def test_first_difference_names_the_dotted_field(old, new, diff):
    assert first_difference(old, new) == diff


def test_refusal_through_the_api_is_a_config_error(tmp_path):
    out = _stored_run(tmp_path)
    cfg = load_experiment_config("b", CONFIG)
    cfg = cfg.model_copy(update={"seed": 6})
    with pytest.raises(ConfigError, match=r"other params or seed \(seed: stored"):
        run_b(cfg, out_dir=out, resume=True, workers=1, progress=False)


def test_a_rendezvous_record_of_an_older_model_version_is_refused_and_others_are_not():
    from mjtestbed.experiments.fingerprint import MODEL_VERSIONS, fingerprint, model_versions

    rec = _today()[0]
    params, seed = rec["params"], rec["seed"]
    assert model_versions(params) == {}  # a supply run of the paper's trial: as it was
    from mjtestbed.kernel.config import load_config
    from mjtestbed.paths import data_dir

    episode = load_config(data_dir("experiments") / "rendezvous_default.toml")
    rv = {**params, "episode": episode.model_dump(mode="json")}
    now = MODEL_VERSIONS["rendezvous"]
    assert model_versions(rv) == {"rendezvous": now}
    old = {**rec, "params": rv, "fingerprint": None}  # written before the version was stored
    assert resume_mismatch(old, rv, seed) == (
        f"rendezvous results version 1 stored, this code computes {now}"
    )
    today = {**old, "model_versions": {"rendezvous": now}, "fingerprint": fingerprint(rv, seed)}
    assert resume_mismatch(today, rv, seed) is None
    assert fingerprint(rv, seed) != fingerprint({**rv, "episode": params["episode"]}, seed)


def test_a_dem_counts_as_what_it_holds_so_a_moved_run_folder_resumes(tmp_path):
    from mjtestbed.experiments.fingerprint import fingerprint
    from mjtestbed.paths import data_dir

    dem = data_dir("terrain") / "jacksboro_fault_dem.tif"
    here, there = tmp_path / "a" / dem.name, tmp_path / "b" / dem.name
    for p in (here, there):
        p.parent.mkdir()
        shutil.copy(dem, p)

    def params(path):
        return {"episode": {"terrain": {"file": str(path), "preset": None}}, "run": 0}

    stored = {"seed": 5, "params": params(here), "fingerprint": fingerprint(params(here), 5)}
    assert fingerprint(params(there), 5) == stored["fingerprint"]  # another checkout, same DEM
    assert resume_mismatch(stored, params(there), 5) is None
    here.unlink()  # a record of today's format, whose old folder is gone, still matches by print
    assert resume_mismatch(stored, params(there), 5) is None
    data = bytearray(there.read_bytes())
    data[-1] ^= 1
    there.write_bytes(bytes(data))  # another DEM under the same name: refused, named
    why = resume_mismatch(stored, params(there), 5)
    assert why is not None and why.startswith("episode.terrain.file")
