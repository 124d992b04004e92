"""A lockstep SUT is told when weather reclassifies the terrain: the changed cells it is sent
rebuild the kernel's classes exactly, and the reference clients drive the storm as ``direct``."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pytest
from sut_helpers import PY_CLIENT, py_cmd

from mjtestbed.kernel import EnvironmentLogicKernel, load_config, run_episode
from mjtestbed.kernel.episode import summarise
from mjtestbed.sut.remote import RemoteSut, SutLink

STORM = Path(__file__).resolve().parents[2] / "experiments" / "storm_clay.toml"
TERRAIN_SUT = Path(__file__).with_name("terrain_sut.py")


def test_the_reclassified_cells_rebuild_the_kernels_classes(tmp_path):
    out = tmp_path / "told.json"
    cfg = load_config(STORM).override({"mission.max_ticks": 220})  # the SUT stands still
    with RemoteSut(SutLink(cmd=py_cmd(TERRAIN_SUT, str(out)))) as sut:
        k = EnvironmentLogicKernel(cfg, 1, sut=sut)
        k.reset()
        while not k.done:
            k.step()
        w = summarise(k).to_dict()["weather"]
        sut.finish({})
    k.close()
    got = json.loads(out.read_text())
    assert [t[:2] for t in got["told"]] == [
        [r["tick"], r["revision"]] for r in w["reclassifications"]
    ]
    assert [t[2] for t in got["told"]] == [r["changed_cells"] for r in w["reclassifications"]]
    assert got["seen"][0] == 0 and got["seen"][-1] == w["terrain_revision"] == 4
    want = hashlib.sha256(k.scenario.analysis.classes.tobytes()).hexdigest()
    assert got["classes_sha256"] == want


@pytest.mark.parametrize("client", ["python", "cpp"])
def test_the_reference_clients_drive_the_storm_as_direct(client, request):
    exe = (
        f"{sys.executable} {PY_CLIENT}"
        if client == "python"
        else request.getfixturevalue("cpp_client")
    )
    cfg = load_config(STORM).override({"sut": "direct"})
    ext = run_episode(cfg, 1, sut_link=SutLink(cmd=f"{exe} {{endpoint}}"))
    builtin = run_episode(cfg, 1)
    assert ext.weather["reclassifications"] and ext.to_dict() == builtin.to_dict()
