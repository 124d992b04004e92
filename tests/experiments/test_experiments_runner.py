"""The experiment runner: seed tree, determinism across workers and backends, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.b import b_tasks, run_b
from mjtestbed.experiments.config import parse_experiment_config
from mjtestbed.experiments.episodes import supply_run
from mjtestbed.experiments.report import public
from mjtestbed.experiments.runner import EPISODES_FILE, EpisodeStore, run_tasks, task_seed

RUNS = 3  # per condition: 6 kinematic supply runs
# A 61 x 61 map with short routes: ~40 ms an episode instead of ~220 ms on the shipped map; the
# runner's seed tree, worker-count independence and resume do not depend on the map.
SMALL_EPISODE = {
    "terrain": {"size": 61, "procedural": {"size": 61}},
    "mission": {"min_distance_m": 30.0, "max_ticks": 300},
}


@pytest.fixture(scope="module")
def cfg_b():
    return parse_experiment_config(
        "b", {"runs": RUNS, "physics": "kinematic", "seed": 11, "episode": SMALL_EPISODE}
    )


@pytest.fixture(scope="module")
def reference(cfg_b):
    """The uninterrupted in-process run every other run must equal."""
    return run_b(cfg_b, workers=1, progress=False)


def _episodes(res):
    return res["_episodes"]


def test_task_seed_is_the_seedsequence_spawn_tree():
    root = np.random.SeedSequence(5)
    child = root.spawn(4)[3]
    words = child.generate_state(2, np.uint32)
    expected = ((int(words[0]) << 32) | int(words[1])) & ((1 << 53) - 1)
    assert task_seed(5, 3) == expected
    grandchild = np.random.SeedSequence(5).spawn(3)[2].spawn(2)[1]
    words = grandchild.generate_state(2, np.uint32)
    assert task_seed(5, 2, 1) == ((int(words[0]) << 32) | int(words[1])) & ((1 << 53) - 1)
    # a node's seed does not depend on its siblings; different nodes differ
    assert len({task_seed(5, i) for i in range(200)}) == 200
    with pytest.raises(ConfigError, match="seed=-1 is below 0"):
        task_seed(-1, 0)


def test_paired_conditions_share_run_seeds(cfg_b):
    tasks = b_tasks(cfg_b)
    by_cond = {}
    for t in tasks:
        by_cond.setdefault(t.params["condition"], []).append(t.seed)
    assert by_cond["permissive"] == by_cond["contested"] == [task_seed(11, i) for i in range(RUNS)]


def test_two_workers_give_the_same_results_as_one(cfg_b, reference, tmp_path):
    res2 = run_b(cfg_b, workers=2, progress=False, out_dir=tmp_path)
    assert _episodes(res2) == _episodes(reference)
    assert public(res2) == public(reference)
    # every episode was written once, as a complete JSON record
    recs = [json.loads(line) for line in (tmp_path / EPISODES_FILE).read_text().splitlines()]
    assert sorted(r["key"] for r in recs) == sorted(t.key for t in b_tasks(cfg_b))


def test_resume_finishes_a_partial_run_identically(cfg_b, reference, tmp_path):
    partial = run_b(cfg_b, workers=1, progress=False, out_dir=tmp_path, limit=2)
    assert sum(1 for e in partial["_episodes"]) == 2
    store = tmp_path / EPISODES_FILE
    first_two = store.read_text().splitlines()
    assert len(first_two) == 2
    # a torn line (the process died mid-write) is dropped, not fatal
    with store.open("ab") as fh:
        fh.write(b'{"key": "permissive/00')
    done = run_b(cfg_b, workers=2, progress=False, out_dir=tmp_path, resume=True)
    assert _episodes(done) == _episodes(reference)
    lines = store.read_text().splitlines()
    assert lines[:2] == first_two  # finished work is kept, not re-run
    assert len(lines) == 2 * RUNS
    # without --resume, an output folder with finished episodes is never overwritten
    with pytest.raises(ConfigError, match="pass --resume"):
        run_b(cfg_b, workers=1, progress=False, out_dir=tmp_path)


def test_resume_refuses_a_changed_config(cfg_b, tmp_path):
    run_b(cfg_b, workers=1, progress=False, out_dir=tmp_path, limit=1)
    changed = parse_experiment_config(
        "b", {**cfg_b.model_dump(mode="json"), "seed": cfg_b.seed + 1}
    )
    with pytest.raises(ConfigError, match="other params or seed"):
        run_b(changed, workers=1, progress=False, out_dir=tmp_path, resume=True)


def test_store_keeps_records_by_key(tmp_path):
    store = EpisodeStore(tmp_path / "e.jsonl")
    store.open()
    store.append({"key": "a", "result": {"v": 1}})
    store.append({"key": "b", "result": {"v": 2}})
    store.close()
    assert {k: r["result"]["v"] for k, r in store.load().items()} == {"a": 1, "b": 2}
    (tmp_path / "bad.jsonl").write_text('not json\n{"key": "a", "result": {}}\n{"key": "b"')
    bad = EpisodeStore(tmp_path / "bad.jsonl")
    assert list(bad.load()) == ["a"]  # corrupt lines are set aside by number, never raised
    assert [(c.line, c.reason) for c in bad.corrupt] == [
        (1, "not valid JSON"),
        (3, "incomplete last line: the run stopped while writing it"),
    ]


def test_runner_rejects_bad_arguments(cfg_b):
    tasks = b_tasks(cfg_b)
    with pytest.raises(ConfigError, match="backend='dask'"):
        run_tasks(supply_run, tasks, backend="dask", progress=False)
    with pytest.raises(ConfigError, match="workers=0 is below 1"):
        run_tasks(supply_run, tasks, workers=0, progress=False)
    with pytest.raises(ConfigError, match="appears twice"):
        run_tasks(supply_run, [tasks[0], tasks[0]], progress=False)


@pytest.mark.slow
def test_ray_gives_the_same_results_as_local(cfg_b, reference, tmp_path):
    pytest.importorskip("ray")
    res = run_b(cfg_b, workers=2, backend="ray", progress=False, out_dir=tmp_path)
    assert _episodes(res) == _episodes(reference)
    assert public(res) == public(reference)
