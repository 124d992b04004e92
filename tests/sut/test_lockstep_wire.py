"""Lockstep frames: the hot-path encoders agree with the pydantic models, the terrain frames
round-trip, and a SUT's bad frames are classified with the field named."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from mjtestbed.icd import fast as icd_fast
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.sut.serve import mission_context
from mjtestbed.sut.wire import (
    _SUT_FRAME,
    TERRAIN_FRAMES,
    CommandReply,
    EpisodeStart,
    FastCommandReply,
    LockstepError,
    Observation,
    Reclassified,
    SutTelemetry,
    TerrainHeader,
    encode,
    encode_observation,
    parse_sut_frame,
    terrain_frames,
)


@pytest.fixture(scope="module")
def kernel(request):
    from mjtestbed.kernel import load_config

    k = EnvironmentLogicKernel(load_config(None).override({"backend": "kinematic"}), 3)
    k.reset()
    k.step()
    request.addfinalizer(k.close)
    return k


def test_encode_observation_parses_to_the_model(kernel):
    st = kernel.states["vehicle-0"]
    data = encode_observation(4, 2, 0.2, kernel.manifest, st)
    obs = Observation.model_validate_json(data)
    tel = SutTelemetry(
        position_m=st.position_m,
        quat_wxyz=st.quat_wxyz,
        velocity_mps=st.velocity_mps,
        speed_mps=st.speed_mps,
        slope_deg=st.slope_deg,
        pitch_deg=st.pitch_deg,
        roll_deg=st.roll_deg,
        slip_left=st.slip_left,
        slip_right=st.slip_right,
        hull_collision_count=st.hull_collision_count,
        immobilised=st.immobilised,
    )
    expected = Observation(
        episode=4, tick=2, sim_time_s=0.2, manifest=kernel.manifest, telemetry=tel
    )
    assert obs == Observation.model_validate_json(encode(expected))
    assert obs.telemetry.position_m == tuple(float(v) for v in st.position_m)  # bit-exact
    assert obs.reclassified is None and b"reclassified" not in data  # only when weather moved
    re = Reclassified(revision=1, tick=2, no_go_fraction=0.5, cells=(3, 9), classes=(0, 2))
    with_re = encode_observation(4, 2, 0.2, kernel.manifest, st, re)
    assert Observation.model_validate_json(with_re) == expected.model_copy(
        update={"reclassified": re}
    )


def test_episode_start_terrain_round_trips(kernel):
    ctx = kernel.mission_context()
    hm = ctx.heightmap
    header = TerrainHeader(
        rows=hm.shape[0],
        cols=hm.shape[1],
        cell_size_m=hm.cell_size_m,
        dy_m=hm.dy_m,
        origin_m=hm.origin_m,
        frames=TERRAIN_FRAMES,
    )
    start = EpisodeStart(
        episode=0, scenario_id=ctx.scenario_id, seed=ctx.seed, entity_id=ctx.entity_id,
        start_xy=ctx.start_xy, goal_xy=ctx.goal_xy, goal_radius_m=ctx.goal_radius_m,
        slope_max_deg=ctx.slope_max_deg, request_pct=ctx.request_pct,
        critical_fuel_pct=ctx.critical_fuel_pct, max_speed_mps=ctx.max_speed_mps,
        max_yaw_rate_rps=ctx.max_yaw_rate_rps, control_rate_hz=1.0 / ctx.dt_s,
        max_ticks=ctx.max_ticks, deadline_s=1.0, terrain=header,
    )  # fmt: skip
    frames = terrain_frames(hm, ctx.slope_deg, ctx.classes)
    got = mission_context(EpisodeStart.model_validate_json(encode(start)), frames)
    np.testing.assert_array_equal(got.heightmap.elevation_m, hm.elevation_m)
    np.testing.assert_array_equal(got.classes, ctx.classes)
    np.testing.assert_array_equal(got.slope_deg, ctx.slope_deg)
    assert got.heightmap.cell_size_m == hm.cell_size_m
    assert got.heightmap.rc_to_xy(3.5, 7.25) == hm.rc_to_xy(3.5, 7.25)
    with pytest.raises(LockstepError, match="'classes' has 5 bytes"):
        mission_context(start, [*frames[:2], b"12345", *frames[3:]])


@pytest.mark.parametrize(
    ("frame", "kind", "words"),
    [
        (b"{", "malformed", "Invalid JSON"),
        (b'{"type":"bogus"}', "malformed", "type"),
        (b'{"type":"ready","episode":-1}', "invalid", "episode"),
        (b'{"type":"hello","protocol":"p","sut_name":"has space"}', "invalid", "sut_name"),
        (b'{"type":"command","episode":0,"command":{"tick":1}}', "invalid", "command"),
        (
            b'{"type":"command","episode":0,"command":{"scenario_id":"s","tick":1,'
            b'"sim_time_s":0.1,"entity_id":"v","speed_mps":1.0,"yaw_rate_rps":0.0}}',
            "invalid",
            "command.schema_version is missing",
        ),
    ],
)
def test_bad_sut_frames_are_classified(frame, kind, words):
    with pytest.raises(LockstepError, match=words) as info:
        parse_sut_frame(frame)
    assert info.value.kind == kind


def test_a_command_reply_parses(kernel):
    data = (
        b'{"type":"command","episode":2,"command":{"schema_version":"%s","scenario_id":"s",'
        b'"tick":5,"sim_time_s":0.5,"entity_id":"vehicle-0","speed_mps":1.5,'
        b'"yaw_rate_rps":-0.25}}' % kernel.manifest.schema_version.encode()
    )
    reply = parse_sut_frame(data)
    assert isinstance(reply, FastCommandReply)  # the hot path
    assert (reply.command.tick, reply.command.speed_mps) == (5, 1.5)
    # The same values as the pydantic models' verdict.
    slow = CommandReply.model_validate_json(data)
    assert (reply.type, reply.episode) == (slow.type, slow.episode)
    assert icd_fast.to_model(reply.command) == slow.command


def _slow_verdict(data: bytes):
    """What the pydantic models alone say of a frame: (type, episode, command dict) or the kind.

    ``schema_version`` is required on the wire, though the models fill in a missing one.
    """
    try:
        frame = _SUT_FRAME.validate_json(data)
    except ValidationError:
        return "refused"
    if "schema_version" not in frame.command.model_fields_set:
        return "refused"
    return frame.type, frame.episode, frame.command.model_dump()


def test_fast_command_path_agrees_with_the_models_on_mutated_frames(kernel):
    """3000 mutated command frames: the fast path accepts exactly what the models accept."""
    rng = np.random.default_rng(11)
    base = {
        "type": "command",
        "episode": 2,
        "command": {
            "schema_version": kernel.manifest.schema_version,
            "scenario_id": "s",
            "tick": 5,
            "sim_time_s": 0.5,
            "entity_id": "vehicle-0",
            "speed_mps": 1.5,
            "yaw_rate_rps": -0.25,
        },
    }
    odd = [None, True, 0, -1, 1.0, 31.0, -10.5, 2**70, "x", "", [], {}, [1.0, 2.0], "vehicle 0"]
    keys = ["left_track_mps", "right_track_mps", "waypoint_m", "request_resupply", "bogus"]
    accepted = 0
    for _ in range(3000):
        frame = json.loads(json.dumps(base))
        target = frame if rng.random() < 0.2 else frame["command"]
        for _ in range(int(rng.integers(1, 3))):
            key = str(rng.choice([*target, *keys]))
            if rng.random() < 0.25:
                target.pop(key, None)
            else:
                target[key] = odd[int(rng.integers(len(odd)))]
        data = json.dumps(frame).encode()
        want = _slow_verdict(data)
        try:
            got = parse_sut_frame(data)
        except LockstepError:
            assert want == "refused", data
            continue
        if isinstance(got, FastCommandReply):
            got = (got.type, got.episode, icd_fast.to_model(got.command).model_dump())
            accepted += 1
        else:
            got = _slow_verdict(data)
        assert got == want, data
    assert accepted > 100  # the mutations also reach the accepting side
