"""``mjtestbed export ros2bag``: a recorded episode (or a folder of them) as a ROS 2 bag."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from mjtestbed.errors import ConfigError

app = typer.Typer(help="Export recorded episodes to other tools' formats.", no_args_is_help=True)


@app.command(name="ros2bag", epilog="Example: mjtestbed export ros2bag out/ep.rrd --out out/ep_bag")
def ros2bag(
    source: Annotated[
        Path,
        typer.Argument(
            help="An episode recording (.rrd, from episode run --record), or a folder of them "
            "(every *.rrd under it, one bag each)."
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", help="The bag folder to create (it must not exist).")
    ],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print what was written as JSON on stdout.")
    ] = False,
) -> None:
    """Write a rosbag2 (MCAP storage) of recorded episodes: odometry, TF, fixes, commands, map.

    Per vehicle N: /vehicle_N/odom (nav_msgs/Odometry), /vehicle_N/gps/fix
    (sensor_msgs/NavSatFix, when the terrain is georeferenced), /vehicle_N/cmd_vel
    (geometry_msgs/Twist, the SUT's commands); and /tf, /tf_static, /fleet/status
    (mjtestbed_msgs/FleetStatus: fuel, status, ammunition), /map (nav_msgs/OccupancyGrid),
    /grid_map (grid_map_msgs/GridMap).
    Play it with: ros2 bag play BAG --clock.
    """
    from mjtestbed.cli.replay import verify
    from mjtestbed.ros2.bag import export_ros2bag, export_run_dir
    from mjtestbed.runtime.resources import prepare_output

    # the bag is written beside its place and moved in when whole: its parent must be writable
    prepare_output(out.absolute().parent, flag="--out", folder=True)

    if source.is_dir():
        recordings = sorted(source.rglob("*.rrd"))
        if not recordings:
            raise ConfigError(f"run folder {source} holds no .rrd recordings")
        for rec in recordings:
            verify(rec)  # a truncated file reads as a shorter episode: refuse it first
        reports = export_run_dir(source, out)
    elif source.exists() or source.suffix == ".rrd":
        verify(source)
        reports = [export_ros2bag(source, out)]
    else:
        raise ConfigError(f"{source} is neither a recording (.rrd) nor a folder")
    if as_json:
        doc = [
            {
                "bag": str(r.path),
                "messages": r.total,
                "topics": r.messages,
                "vehicles": r.vehicles,
                "georeferenced": r.georeferenced,
            }
            for r in reports
        ]
        sys.stdout.write(json.dumps(doc if source.is_dir() else doc[0], indent=2) + "\n")
        return
    err = Console(stderr=True, soft_wrap=True, highlight=False)
    for r in reports:
        fix = "with NavSatFix" if r.georeferenced else "no NavSatFix (not georeferenced)"
        err.print(
            f"{r.path}: {r.total} messages on {len(r.messages)} topics, "
            f"{len(r.vehicles)} vehicles, {fix}"
        )
    err.print(f"play it: ros2 bag play {reports[0].path} --clock")
