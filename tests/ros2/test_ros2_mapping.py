"""The message mapping: exact round trips, rosbags' own bytes, REP 103/105 geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjtestbed.enums import OperationalStatus, TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.ros2 import mapping as m
from mjtestbed.ros2.types import CLOCK, VEHICLE_STATUS, msgs_dir, typestore

RNG = np.random.default_rng(31)
NAMES = [m.VehicleNames(f"vehicle-{i}", f"vehicle_{i}" + "x" * (i % 5)) for i in range(7)]


def _unit(n: int, k: int = 4) -> np.ndarray:
    q = RNG.normal(size=(n, k))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _stamps(n: int) -> np.ndarray:
    return np.sort(RNG.integers(0, 2**31 * 10**9 - 1, n))


def _t(a) -> tuple:
    return tuple(float(v) for v in a)


@pytest.mark.parametrize("names", NAMES[:5], ids=lambda v: v.ns)
def test_odometry_round_trip_and_reference_bytes(names):
    n = 6
    st, pos, q = _stamps(n), RNG.normal(size=(n, 3)) * 1e3, _unit(n)
    lin, ang = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))
    cdr = m.encode_odometry(names, st, pos, q, lin, ang)
    for i in range(n):
        state = m.OdometryState(
            int(st[i]), names.odom_frame, names.base_frame, _t(pos[i]), _t(q[i]),
            _t(lin[i]), _t(ang[i]),
        )  # fmt: skip
        assert cdr[i] == m.odometry_cdr(state)  # the column encoder writes rosbags' bytes
        assert m.odometry_from_cdr(cdr[i]) == state


@pytest.mark.parametrize("names", NAMES[:5], ids=lambda v: v.ns)
def test_navsatfix_round_trip_and_reference_bytes(names):
    n = 5
    st = _stamps(n)
    lla = np.column_stack([RNG.uniform(-89, 89, n), RNG.uniform(-180, 180, n), RNG.normal(size=n)])
    cdr = m.encode_fix(names, st, lla)
    for i in range(n):
        state = m.FixState(int(st[i]), names.base_frame, *map(float, lla[i]))
        assert cdr[i] == m.fix_cdr(state)
        assert m.fix_from_cdr(cdr[i]) == state
    msg = typestore().deserialize_cdr(cdr[0], "sensor_msgs/msg/NavSatFix")
    fix_t = typestore().types["sensor_msgs/msg/NavSatFix"]
    status_t = typestore().types["sensor_msgs/msg/NavSatStatus"]
    assert (msg.status.status, msg.status.service) == (status_t.STATUS_FIX, status_t.SERVICE_GPS)
    assert msg.position_covariance_type == fix_t.COVARIANCE_TYPE_KNOWN == 3


@pytest.mark.parametrize("n", [1, 2, 7])
def test_fleet_status_round_trip_and_reference_bytes(n):
    statuses = list(OperationalStatus)
    names = NAMES[:n]
    t = len(statuses) + 1
    st = _stamps(t)
    fuel = RNG.uniform(0, 100, (t, n))
    speed = RNG.uniform(0, 5, (t, n))
    slope = RNG.uniform(0, 40, (t, n))
    speed[0, 0], slope[1, -1] = np.nan, np.nan  # not reported
    ammo = RNG.integers(0, 2**32, (t, n))
    status = [[statuses[(k + j) % len(statuses)] for j in range(n)] for k in range(t)]
    code = np.array([[m.STATUS_CODES[x] for x in row] for row in status])
    cdr = m.encode_fleet_status(names, st, fuel, speed, slope, ammo, code)
    for k in range(t):
        states = [
            m.StatusState(
                int(st[k]), v.base_frame, v.entity_id, float(fuel[k, j]),
                None if np.isnan(speed[k, j]) else float(speed[k, j]),
                None if np.isnan(slope[k, j]) else float(slope[k, j]),
                int(ammo[k, j]), status[k][j],
            )
            for j, v in enumerate(names)
        ]  # fmt: skip
        assert cdr[k] == m.fleet_status_cdr(int(st[k]), states)  # rosbags' own bytes
        assert m.fleet_status_from_cdr(cdr[k]) == (int(st[k]), states)
        one = m.status_cdr(states[0])
        assert m.status_from_cdr(one) == states[0]


def test_status_codes_are_the_msg_constants():
    text = (msgs_dir() / "VehicleStatus.msg").read_text()
    for status, code in m.STATUS_CODES.items():
        assert f"uint8 {status.value}={code}" in text
    msg_t = typestore().types[VEHICLE_STATUS]
    assert {s.value: getattr(msg_t, s.value) for s in m.STATUS_CODES} == {
        s.value: c for s, c in m.STATUS_CODES.items()
    }


def test_status_refuses_ammo_beyond_uint32():
    with pytest.raises(ConfigError, match="ammo"):
        m.encode_fleet_status(NAMES[:1], [0], [[1.0]], [[0.0]], [[0.0]], [[2**32]], [[0]])


@pytest.mark.parametrize("n", [1, 2, 7])
def test_tf_round_trip_and_reference_bytes(n):
    frames = [(v.odom_frame, v.base_frame) for v in NAMES[:n]]
    t = 4
    st, pos, q = _stamps(t), RNG.normal(size=(t, n, 3)), _unit(t * n).reshape(t, n, 4)
    cdr = m.encode_tf(frames, st, pos, q)
    for k in range(t):
        assert cdr[k] == m.tf_cdr(int(st[k]), frames, pos[k], q[k])
        got = m.tf_from_cdr(cdr[k])
        want = [(int(st[k]), p, c, _t(pos[k, j]), _t(q[k, j])) for j, (p, c) in enumerate(frames)]
        assert got == want


def test_static_tf_puts_each_odom_on_the_map():
    got = m.static_tf_cdr(NAMES[:3])
    assert m.tf_from_cdr(got) == [
        (0, "map", v.odom_frame, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)) for v in NAMES[:3]
    ]


def test_twist_round_trip_is_exact():
    for vals in [(1.25, -0.5), (0.0, 0.0), (-3.0, 1e-9, 0.1, 0.2, 0.3, 0.4)]:
        state = m.TwistState(*vals)
        assert m.twist_from_cdr(m.twist_cdr(state)) == state
    msg = typestore().deserialize_cdr(
        m.twist_cdr(m.TwistState(2.0, 0.3)), "geometry_msgs/msg/Twist"
    )
    assert (msg.linear.x, msg.angular.z) == (2.0, 0.3)  # forward is +x, yaw rate about +z


def test_clock_carries_the_stamp():
    msg = typestore().deserialize_cdr(m.clock_cdr(12_345_678_901), CLOCK)
    assert (msg.clock.sec, msg.clock.nanosec) == (12, 345_678_901)


def _grid(rows=4, cols=5, res=0.5) -> m.GridState:
    elev = RNG.normal(size=(rows, cols)).astype(np.float32) + 100
    elev[1, 2] = np.nan
    classes = RNG.integers(0, 3, (rows, cols)).astype(np.uint8)
    classes[0, 0] = TerrainClass.NO_GO  # north-west post
    classes[-1, -1] = TerrainClass.MOBILITY_CORRIDOR  # south-east post
    return m.GridState(7, (10.0, -20.0), res, elev, classes)


def test_occupancy_grid_round_trip_and_orientation():
    g = _grid()
    stamp, corner, res, cells = m.occupancy_from_cdr(m.occupancy_grid_cdr(g))
    assert (stamp, res) == (7, 0.5)
    assert corner == (10.0 - 0.25, -20.0 - 0.25)  # cell (0, 0) is centred on the SW post
    np.testing.assert_array_equal(cells, g.occupancy)
    assert cells[1, 2] == m.UNKNOWN and cells[0, 0] == m.OCCUPIED
    raw = typestore().deserialize_cdr(m.occupancy_grid_cdr(g), "nav_msgs/msg/OccupancyGrid")
    rows, cols = g.classes.shape
    assert (raw.info.width, raw.info.height) == (cols, rows)
    # ROS rows run northward from the origin: the NW post is the first cell of the last row
    assert raw.data[(rows - 1) * cols] == m.OCCUPIED
    assert raw.header.frame_id == "map"


def test_grid_map_round_trip_and_layout():
    g = _grid()
    back = m.grid_map_from_cdr(m.grid_map_cdr(g))
    np.testing.assert_array_equal(back.elevation_m, g.elevation_m)  # NaN where nodata
    np.testing.assert_array_equal(back.classes, g.classes)
    assert (back.stamp_ns, back.resolution_m) == (g.stamp_ns, g.resolution_m)
    assert back.origin_m == pytest.approx(g.origin_m, abs=1e-12)
    raw = typestore().deserialize_cdr(m.grid_map_cdr(g), "grid_map_msgs/msg/GridMap")
    rows, cols = g.classes.shape
    assert list(raw.layers) == ["elevation", "terrain_class"]
    assert (raw.info.length_x, raw.info.length_y) == (cols * 0.5, rows * 0.5)
    centre = raw.info.pose.position
    assert (centre.x, centre.y) == (10.0 + (cols - 1) * 0.25, -20.0 + (rows - 1) * 0.25)
    dims = raw.data[0].layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [
        ("column_index", rows, rows * cols), ("row_index", cols, cols)
    ]  # fmt: skip
    # grid_map's cell (0, 0) is the +x, +y corner: the north-east post
    assert raw.data[0].data[0] == g.elevation_m[0, cols - 1]
    assert raw.data[0].data[1] == g.elevation_m[0, cols - 2]  # then along -x


def test_world_to_body_follows_rep_103():
    # heading 90 deg (facing north): a northward velocity is forward (+x body)
    yaw = math.pi / 2
    q = np.array([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
    np.testing.assert_allclose(m.world_to_body(q, [[0.0, 2.0, 0.0]]), [[2.0, 0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(
        m.world_to_body(q, [[1.0, 0.0, 0.0]]), [[0.0, -1.0, 0.0]], atol=1e-15
    )


def test_body_rates_of_a_steady_turn():
    rate, n, dt_ns = 0.3, 6, 100_000_000
    stamps = np.arange(n) * dt_ns
    yaw = rate * stamps / 1e9
    q = np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)])
    w = m.body_rates(stamps, q)
    np.testing.assert_array_equal(w[0], [0.0, 0.0, 0.0])  # no previous orientation
    np.testing.assert_allclose(w[1:], np.tile([0.0, 0.0, rate], (n - 1, 1)), atol=1e-12)


def test_ros_names():
    assert m.ros_name("vehicle-0") == "vehicle_0"
    assert m.ros_name("dis-1-2-3") == "dis_1_2_3"
    assert m.ros_name("7up") == "v_7up"
    names = m.names_for(["vehicle-0", "vehicle-12"])
    assert names["vehicle-12"].topic("odom") == "/vehicle_12/odom"
    assert names["vehicle-0"].base_frame == "vehicle_0/base_link"
    with pytest.raises(ConfigError, match="both map to the ROS name 'a_b'"):
        m.names_for(["a-b", "a.b"])


def test_grid_state_of_square_posts_is_the_heightmap():
    from mjtestbed.terrain.heightmap import Heightmap

    elev = np.arange(12, dtype=np.float32).reshape(3, 4)
    nodata = np.zeros((3, 4), bool)
    nodata[2, 3] = True
    hm = Heightmap.from_array(elev, 0.5, origin_m=(100.0, 200.0), nodata=nodata)
    classes = np.full((3, 4), TerrainClass.KEY_TERRAIN, np.uint8)
    g, note = m.grid_state(hm, classes, stamp_ns=5)
    assert (g.origin_m, g.resolution_m, g.stamp_ns) == ((100.0, 200.0), 0.5, 5)
    want = elev.copy()
    want[2, 3] = np.nan
    np.testing.assert_array_equal(g.elevation_m, want)
    assert "one cell per heightmap post" in note


def test_grid_state_resamples_posts_that_are_not_square():
    from mjtestbed.terrain.heightmap import Heightmap

    # 2 m east-west, 1 m north-south (as a geographic DEM): square 1 m cells, nearest post
    elev = np.array([[0, 1, 2], [10, 11, 12], [20, 21, 22]], np.float32)
    hm = Heightmap.from_array(elev, (2.0, 1.0), origin_m=(0.0, 0.0))
    classes = np.array([[0, 1, 2], [2, 1, 0], [1, 1, 1]], np.uint8)
    g, note = m.grid_state(hm, classes)
    assert g.resolution_m == 1.0 and g.elevation_m.shape == (3, 5) and "resampled" in note
    # the posts themselves stay where they were: columns 0, 2, 4 are x = 0, 2, 4 m
    np.testing.assert_array_equal(g.elevation_m[:, ::2], elev)
    np.testing.assert_array_equal(g.classes[:, ::2], classes)
