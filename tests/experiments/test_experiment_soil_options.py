"""``experiment b|c|sensitivity --soil-*``: every episode of the experiment on that soil layer."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mjtestbed.cli.experiment import _load
from mjtestbed.cli.soil_options import soil_overrides
from mjtestbed.errors import ConfigError

WET = soil_overrides("wet", None, None, None, None, "10,8")


@pytest.mark.parametrize("name", ["b", "c", "sensitivity"])
def test_the_soil_options_reach_every_episode_of_the_experiment(name):
    from mjtestbed.experiments.b import b_tasks
    from mjtestbed.experiments.c import c_tasks
    from mjtestbed.experiments.sensitivity import sweep_tasks

    cfg = _load(name, None, None, 1, soil=WET)
    tasks = {"b": b_tasks, "c": c_tasks, "sensitivity": sweep_tasks}[name](cfg)
    soils = {repr(t.params["episode"]["terrain"]["soil"]) for t in tasks}
    (soil,) = soils  # every task, every terrain of C's axis
    assert "'climate': 'wet'" in soil and "'rain_mm_h': 10.0" in soil and "'rain_h': 8.0" in soil
    plain = _load(name, None, None, 1)
    assert plain.episode.get("terrain", {}).get("soil") is None  # without them: no soil layer


def test_experiment_a_refuses_the_soil_options_in_one_line():
    with pytest.raises(ConfigError, match=r"experiment a judges spawns .* b, c and sensitivity"):
        _load("a", None, None, 1, soil=WET)
    r = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "experiment", "a", "--soil-climate", "wet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
