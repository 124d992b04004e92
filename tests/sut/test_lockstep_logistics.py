"""The logistics planner as the SUT (``resupply.planner = "external"``, lockstep protocol 2):
a client in another process reads the logistics view each tick and gives the orders."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mjtestbed.experiments.c import c_episode
from mjtestbed.experiments.config import load_experiment_config
from mjtestbed.experiments.episodes import base_episode_dict
from mjtestbed.kernel import run_episode
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.sut.remote import RemoteSut, SutLink

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "bridge" / "clients" / "python" / "sut_client.py"
SEED = 3  # at 4 threats: 9 orders, dispatches and denials, two units starve, a tanker is lost


@pytest.fixture(scope="module")
def stress():
    """Experiment C's episode at its highest threat density, every unit driven as direct."""
    cfg = load_experiment_config("c")
    ep = c_episode(base_episode_dict(cfg.episode), cfg.threat, "nearest", 4, "kinematic")
    return EpisodeConfig.model_validate(ep).override({"sut": "direct"})


@pytest.fixture(scope="module")
def builtin(stress):
    return run_episode(stress, SEED).to_dict()


def _external(stress, cmd: str, **extra):
    ep = stress.override({"resupply.planner": "external", **extra})
    with RemoteSut(SutLink(cmd=f"{cmd} {{endpoint}}")) as sut:
        return run_episode(ep, SEED, sut=sut).to_dict()


@pytest.mark.parametrize("client", ["python", "cpp"])
def test_an_external_nearest_gives_the_builtin_episode_byte_for_byte(
    stress, builtin, client, request
):
    cmd = (
        f"{sys.executable} {CLIENT}"
        if client == "python"
        else request.getfixturevalue("cpp_client")
    )
    ext = _external(stress, f"{cmd} --logistics")
    assert builtin["logistics_orders"]["orders"] >= 5 and builtin["service"]["denial"] >= 0
    assert sum(v["service"]["denial"] for v in builtin["vehicles"]) >= 1
    # the config differs in resupply.planner alone; every other field is the same
    assert ext.pop("config_hash") != builtin["config_hash"]
    assert ext == {k: v for k, v in builtin.items() if k != "config_hash"}


BAD_CLIENT = """
import json, sys
sys.path.insert(0, {client_dir!r})
import sut_client as c

real = c.nearest_orders


def orders(view):
    if state["asked"] and state["refusals"] is None:
        state["refusals"] = view["refusals"]
        open({out!r}, "w").write(json.dumps(view["refusals"]))
    if view["requests"] and not state["asked"]:
        state["asked"] = True
        who = view["requests"][0]["customer"]
        free = [t["id"] for t in view["tankers"] if t["customer"] is None and not t["lost"]]
        return [
            {{"op": "dispatch", "tanker": "no-such-tanker", "customer": who}},
            {{"op": "dispatch", "tanker": free[0], "customer": who,
              "rendezvous_xy": [-5000.0, -5000.0]}},
            {{"op": "restock", "tanker": free[0], "depot": "dry"}},
            {{"op": "fly", "tanker": free[0]}},
            {{"op": "deny", "customer": "nobody"}},
        ] + real(view)
    return real(view)


state = {{"asked": False, "refusals": None}}
c.nearest_orders = orders
sys.exit(c.main(sys.argv[1], fleet=True, logistics=True))
"""


def test_bad_orders_are_refused_counted_and_reported_while_the_episode_goes_on(stress, tmp_path):
    out = tmp_path / "refusals.json"
    script = tmp_path / "bad_planner.py"
    script.write_text(
        textwrap.dedent(BAD_CLIENT.format(client_dir=str(CLIENT.parent), out=str(out)))
    )
    depots = [d.model_dump(mode="json") for d in stress.resupply.depots]
    dry = {"id": "dry", "xy": "sampled", "stock_pct": 0.0}
    s = _external(stress, f"{sys.executable} {script}", **{"resupply.depots": [*depots, dry]})
    assert s["outcome"] != "SUT_FAULT" and s["sut_fault"] is None
    assert s["ticks"] > 100  # it ran on after the refusals
    counts = s["logistics_orders"]
    assert counts["refused"] == 5
    assert counts["refused_by_op"] == {"deny": 1, "dispatch": 2, "fly": 1, "restock": 1}
    refusals = json.loads(out.read_text())  # what the planner read in the next view
    assert [r["index"] for r in refusals] == [0, 1, 2, 3, 4]
    reasons = [r["reason"] for r in refusals]
    assert "tanker: 'no-such-tanker' is not one of the tankers" in reasons[0]
    assert "rendezvous_xy: (-5000, -5000) is off the map or on NO_GO ground" in reasons[1]
    assert "depot: 'dry' is empty" in reasons[2]
    assert "does not match any of the expected tags" in reasons[3] and "'fly'" in reasons[3]
    assert "customer: 'nobody' has no request waiting" in reasons[4]


def test_a_protocol_1_sut_cannot_plan_the_logistics(stress):
    s = _external(stress, f"{sys.executable} {CLIENT}")
    assert s["outcome"] == "SUT_FAULT" and s["sut_fault"] == "protocol"
    assert "the logistics to plan" in s["reason"] and "mjtestbed-lockstep/2" in s["reason"]


def test_an_external_planner_without_a_lockstep_sut_is_a_one_line_error():
    proc = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "episode", "run", "--config",
         str(ROOT / "experiments" / "rendezvous_default.toml"),
         "--set", "resupply.planner=external"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "resupply.planner='external'" in proc.stderr and "--sut-cmd" in proc.stderr
