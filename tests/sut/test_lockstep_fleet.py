"""Lockstep protocol 2: one SUT commands every unit of a fleet, one message a tick each way."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from mjtestbed.kernel import run_episode
from mjtestbed.kernel.config import load_config
from mjtestbed.sut.remote import RemoteSut, SutLink

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "bridge" / "clients" / "python" / "sut_client.py"
UNITS = [{"id": "u0", "spawn": "sampled", "goal": "sampled"}] + [
    {"id": f"u{i}", "spawn": "sampled", "goal": "sampled", "sut": "external"} for i in range(1, 5)
]


@pytest.fixture(scope="module")
def cfg():
    return load_config(None).override(
        {"backend": "kinematic", "sut": "direct", "fleet.units": UNITS}
    )


@pytest.mark.parametrize("client", ["python", "cpp"])
def test_a_protocol_2_client_commands_five_units_as_five_builtin_planners(cfg, client, request):
    cmd = (
        f"{sys.executable} {CLIENT}"
        if client == "python"
        else request.getfixturevalue("cpp_client")
    )
    with RemoteSut(SutLink(cmd=f"{cmd} --fleet {{endpoint}}")) as sut:
        ext = run_episode(cfg, 4, sut=sut)
        assert sut.protocol == "mjtestbed-lockstep/2"
    builtin = run_episode(cfg.override({"fleet.units": [dict(u, sut="direct") for u in UNITS]}), 4)
    assert [v.id for v in ext.vehicles] == ["u0", "u1", "u2", "u3", "u4"]
    assert all(v.outcome is not None for v in ext.vehicles)
    assert ext.vehicles == builtin.vehicles  # per-unit outcomes, figures, fuel: byte for byte
    assert (ext.outcome, ext.reason, ext.ticks) == (builtin.outcome, builtin.reason, builtin.ticks)


def test_a_protocol_1_client_given_several_units_faults_at_the_start(cfg):
    with RemoteSut(SutLink(cmd=f"{sys.executable} {CLIENT} {{endpoint}}")) as sut:
        s = run_episode(cfg, 4, sut=sut)
    assert s.outcome.value == "SUT_FAULT" and s.sut_fault == "protocol"
    assert "gives the SUT 5 units" in s.reason and "mjtestbed-lockstep/2" in s.reason


def test_a_fleet_command_that_misses_a_unit_ends_the_episode_invalid(cfg, tmp_path):
    bad = tmp_path / "bad_client.py"
    bad.write_text(
        textwrap.dedent(
            f"""
            import json, sys
            sys.path.insert(0, {str(CLIENT.parent)!r})
            import sut_client as c
            import zmq
            sock = zmq.Context().socket(zmq.DEALER)
            sock.connect(sys.argv[1])
            send = lambda m: sock.send(json.dumps(m).encode())
            send({{"type": "hello", "protocol": c.PROTOCOL_FLEET, "sut_name": "direct"}})
            while True:
                msg = json.loads(sock.recv_multipart()[0])
                if msg["type"] == "fleet_episode_start":
                    drivers = c.unit_drivers(msg)
                    send({{"type": "ready", "episode": msg["episode"]}})
                elif msg["type"] == "fleet_observation":
                    units = msg["units"][1:] if msg["tick"] == 5 else msg["units"]  # drops one
                    cmds = [drivers[u["entity_id"]].command(msg, u["telemetry"]) for u in units]
                    send({{"type": "fleet_command", "episode": msg["episode"], "commands": cmds}})
                elif msg["type"] in ("shutdown", "reject"):
                    break
            """
        )
    )
    with RemoteSut(SutLink(cmd=f"{sys.executable} {bad} {{endpoint}}")) as sut:
        s = run_episode(cfg, 4, sut=sut)
    assert s.outcome.value == "SUT_FAULT" and s.sut_fault == "invalid" and s.ticks == 5
    assert "must command each of" in s.reason and "'u0'" in s.reason
