"""A bag of a recorded episode, read back with rosbags and mcap, equals the recording."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML
from scipy.spatial.transform import Rotation

from mjtestbed.ros2 import export_ros2bag
from mjtestbed.ros2 import mapping as m
from mjtestbed.ros2.types import typestore
from mjtestbed.terrain.geo import GeoReference
from mjtestbed.twin.sources import terrain_from_rrd

NS = 1_000_000_000


@pytest.fixture(scope="module")
def bag(episode, tmp_path_factory):
    return export_ros2bag(episode.path, tmp_path_factory.mktemp("bags") / "ep_bag")


@pytest.fixture(scope="module")
def geo_bag(geo_episode, tmp_path_factory):
    return export_ros2bag(geo_episode.path, tmp_path_factory.mktemp("bags") / "geo_bag")


def _messages(path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(path) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def _custom_data(path) -> dict[str, str]:
    meta = YAML(typ="safe").load((path / "metadata.yaml").read_text())
    return meta["rosbag2_bagfile_information"]["custom_data"]


def _stamp(manifest: dict) -> int:
    return round(manifest["sim_time_s"] * NS)


def test_every_pose_equals_the_recording(episode, bag):
    msgs = _messages(bag.path)
    vehicle_kinds = ("TRACKED_VEHICLE", "WHEELED_VEHICLE")
    ids = [e["id"] for e in episode.manifests[0]["entities"] if e["kind"] in vehicle_kinds]
    assert any(e["kind"] not in vehicle_kinds for e in episode.manifests[0]["entities"])
    assert bag.vehicles == ids == ["vehicle-0", "vehicle-1", "vehicle-2"]
    fleet = {t: m.fleet_status_from_cdr(raw) for t, raw in msgs["/fleet/status"]}
    assert len(fleet) == len(episode.manifests) + 1
    for eid in ids:
        names = m.names_for(ids)[eid]
        odom = {t: m.odometry_from_cdr(raw) for t, raw in msgs[names.topic("odom")]}
        status = {t: next(v for v in f[1] if v.entity_id == eid) for t, f in fleet.items()}
        for man in episode.manifests:  # ticks 1..N as the kernel handed them out
            ent = next(e for e in man["entities"] if e["id"] == eid)
            o = odom[_stamp(man)]  # the message at the recorded time ...
            assert o.stamp_ns == _stamp(man)  # ... is stamped with it
            assert (o.frame_id, o.child_frame_id) == (names.odom_frame, names.base_frame)
            assert o.position_m == tuple(ent["position_m"])  # float64 carried exactly
            w, x, y, z = ent["quat_wxyz"]
            assert o.quat_xyzw == (x, y, z, w)
            # the body-frame twist rotates back to the manifest's ENU velocity (scipy's rotation)
            world = Rotation.from_quat(o.quat_xyzw).apply(o.linear_mps)
            np.testing.assert_allclose(world, ent["velocity_mps"], rtol=0, atol=1e-12)
            s = status[_stamp(man)]
            assert (s.fuel_pct, s.status.value, s.ammo) == (
                ent["fuel_pct"],
                ent["status"],
                ent["ammo"],
            )
            assert s.speed_mps == ent.get("speed_mps") and s.frame_id == names.base_frame
        assert len(odom) == len(episode.manifests) + 1  # and the spawn manifest, tick 0
    tf = msgs["/tf"]
    assert len(tf) == len(episode.manifests) + 1
    last = episode.manifests[-1]
    got = {child: xyz for _, _, child, xyz, _ in m.tf_from_cdr(tf[-1][1])}
    for ent in last["entities"]:
        if ent["kind"] in vehicle_kinds:
            assert got[f"{m.ros_name(ent['id'])}/base_link"] == tuple(ent["position_m"])


def test_commands_are_the_kernel_commands(episode, bag):
    cmd = _messages(bag.path)["/vehicle_0/cmd_vel"]
    assert len(cmd) == len(episode.commands)
    by_stamp = dict(cmd)
    for tick, (fwd, yaw) in episode.commands.items():
        # the command of tick k is given on seeing tick k - 1: stamped at t(k - 1)
        t = round((tick - 1) * episode.dt_s * NS)
        twist = m.twist_from_cdr(by_stamp[t])
        assert (twist.forward_mps, twist.yaw_rate_rps) == (fwd, yaw)
    assert any(f != 0 for f, _ in episode.commands.values())  # the SUT did drive


def test_map_and_grid_map_are_the_recorded_terrain(episode, bag):
    msgs = _messages(bag.path)
    terrain = terrain_from_rrd(episode.path)
    hm = terrain.heightmap
    _, corner, res, cells = m.occupancy_from_cdr(msgs["/map"][0][1])
    assert res == pytest.approx(hm.cell_size_m[0])
    assert corner == (hm.origin_m[0] - res / 2, hm.origin_m[1] - res / 2)
    np.testing.assert_array_equal(cells == m.OCCUPIED, terrain.classes == 0)
    grid = m.grid_map_from_cdr(msgs["/grid_map"][0][1])
    np.testing.assert_array_equal(grid.elevation_m, hm.elevation_m.astype(np.float32))
    np.testing.assert_array_equal(grid.classes, terrain.classes)
    static = m.tf_from_cdr(msgs["/tf_static"][0][1])
    assert [(p, c) for _, p, c, _, _ in static] == [("map", f"vehicle_{i}/odom") for i in range(3)]


def test_mcap_passes_the_reference_reader(bag):
    mcap_file = next(bag.path.glob("*.mcap"))
    with mcap_file.open("rb") as f:
        reader = make_reader(f)
        schemas: dict[str, str] = {}
        count = 0
        for schema, channel, _message in reader.iter_messages():
            schemas[channel.topic] = schema.name
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            count += 1
        summary = reader.get_summary()
    assert count == bag.total == summary.statistics.message_count
    assert schemas["/vehicle_1/odom"] == "nav_msgs/msg/Odometry"
    assert schemas["/tf"] == schemas["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert schemas["/vehicle_0/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert schemas["/map"] == "nav_msgs/msg/OccupancyGrid"
    assert schemas["/grid_map"] == "grid_map_msgs/msg/GridMap"
    assert schemas["/fleet/status"] == "mjtestbed_msgs/msg/FleetStatus"
    # each schema carries its full definition, so a viewer decodes without ROS installed
    gm = next(s for s in summary.schemas.values() if s.name == "grid_map_msgs/msg/GridMap")
    assert b"grid_map_msgs/GridMapInfo info" in gm.data and b"MSG: std_msgs/Header" in gm.data


def test_no_georeference_means_no_navsatfix_and_says_so(bag):
    assert not bag.georeferenced
    assert not any(t.endswith("gps/fix") for t in bag.messages)
    data = _custom_data(bag.path)
    assert data["mjtestbed.georeferenced"] == "false"
    assert data["mjtestbed.navsatfix"].startswith("absent: no georeference")
    assert data["mjtestbed.vehicles"] == "vehicle-0,vehicle-1,vehicle-2"


def test_a_georeferenced_episode_has_fixes(geo_episode, geo_bag):
    assert geo_bag.georeferenced
    data = _custom_data(geo_bag.path)
    assert data["mjtestbed.georeferenced"] == "true"
    fixes = _messages(geo_bag.path)["/vehicle_2/gps/fix"]
    origin = geo_episode.geo_origin
    geo = GeoReference.at(*origin)
    man = geo_episode.manifests[-1]
    ent = next(e for e in man["entities"] if e["id"] == "vehicle-2")
    fix = m.fix_from_cdr(dict(fixes)[_stamp(man)])
    lat, lon, h = geo.world_to_geodetic(np.array(ent["position_m"]))
    assert (fix.lat_deg, fix.lon_deg, fix.alt_m) == (float(lat), float(lon), float(h))
    assert fix.lat_deg == pytest.approx(origin[0], abs=0.01)  # a 160 m map near the origin
    assert fix.alt_m == pytest.approx(origin[2] + ent["position_m"][2])
    assert fix.frame_id == "vehicle_2/base_link"


def test_same_recording_same_bytes(episode, bag, tmp_path):
    again = export_ros2bag(episode.path, tmp_path / bag.path.name)
    for name in ("metadata.yaml", f"{bag.path.name}.mcap"):
        assert (again.path / name).read_bytes() == (bag.path / name).read_bytes()


def test_the_bag_decodes_with_the_shared_typestore(bag):
    # every message of every topic deserialises (no topic with bytes of another type)
    store = typestore()
    with Reader(bag.path) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)


def test_a_fleet_gives_every_unit_its_topics_and_commands(fleet_episode, tmp_path):
    bag = export_ros2bag(fleet_episode.path, tmp_path / "fleet_bag")
    units = ["alpha", "bravo", "charlie"]
    assert bag.vehicles == units == sorted(fleet_episode.unit_commands)
    msgs = _messages(bag.path)
    for eid in units:
        assert len(msgs[f"/{eid}/odom"]) == len(fleet_episode.manifests) + 1
        cmd = dict(msgs[f"/{eid}/cmd_vel"])
        for tick, (fwd, yaw) in fleet_episode.unit_commands[eid].items():
            twist = m.twist_from_cdr(cmd[round((tick - 1) * fleet_episode.dt_s * NS)])
            assert (twist.forward_mps, twist.yaw_rate_rps) == (fwd, yaw)
    # the units drive apart: their commands differ
    assert len({tuple(c.values()) for c in fleet_episode.unit_commands.values()}) == 3
    _, fleet = m.fleet_status_from_cdr(msgs["/fleet/status"][-1][1])
    assert [v.entity_id for v in fleet] == units
