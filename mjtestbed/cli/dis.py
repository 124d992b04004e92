"""``mjtestbed dis listen``: hear a DIS exercise on UDP and print what it holds."""

from __future__ import annotations

import json
import signal
import sys
import time
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="DIS (IEEE 1278.1): listen to an exercise.", no_args_is_help=True)


def _summary(receiver: Any, entities: dict, detonations: list, wall_s: float) -> dict[str, Any]:
    import numpy as np

    from mjtestbed.terrain.geo import GeoReference

    wgs84 = GeoReference.at(0.0, 0.0)  # any origin: only ECEF -> geodetic is used
    rows = []
    for key in sorted(entities):
        rec, n = entities[key]
        lat, lon, h = wgs84.ecef_to_geodetic(np.array(rec.location_ecef_m))
        rows.append(
            {
                "entity": "{}:{}:{}".format(*key),
                "exercise": rec.exercise,
                "marking": rec.marking,
                "force_id": rec.force_id,
                "entity_type": ".".join(str(v) for v in rec.entity_type),
                "lat_deg": round(float(lat), 7),
                "lon_deg": round(float(lon), 7),
                "alt_m": round(float(h), 2),
                "speed_mps": round(float(np.linalg.norm(rec.velocity_ecef_mps)), 2),
                "dr_algorithm": rec.dr_algorithm,
                "updates": n,
            }
        )
    dets = []
    for rec in detonations:
        lat, lon, h = wgs84.ecef_to_geodetic(np.array(rec.location_ecef_m))
        dets.append(
            {
                "firing": "{}:{}:{}".format(*rec.firing),
                "lat_deg": round(float(lat), 7),
                "lon_deg": round(float(lon), 7),
                "alt_m": round(float(h), 2),
                "munition_type": ".".join(str(v) for v in rec.munition_type),
                "result": rec.result,
            }
        )
    return {
        "address": f"{receiver.address[0]}:{receiver.address[1]}",
        "wall_s": round(wall_s, 3),
        **receiver.counts.as_dict(),
        "entities": rows,
        "detonations": dets,
    }


@app.command("listen", epilog="Example: mjtestbed dis listen --port 3003 --duration 30")
def listen(
    port: Annotated[int, typer.Option(min=0, max=65535, help="UDP port to listen on.")] = 3000,
    host: Annotated[str, typer.Option(help="Bind address (loopback unless given).")] = "127.0.0.1",
    exercise: Annotated[
        int | None, typer.Option(min=0, max=255, help="Keep this exercise only (default: all).")
    ] = None,
    duration: Annotated[
        float | None, typer.Option(min=0.0, help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
    count: Annotated[
        int | None,
        typer.Option(min=1, help="Stop after this many usable PDUs (default: no limit)."),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object.")
    ] = False,
) -> None:
    """Listen to DIS PDUs and print a summary: entities, detonations, drops by reason."""
    from mjtestbed.transport.dis import DisReceiver
    from mjtestbed.transport.dis_pdu import EntityStateRecord

    receiver = DisReceiver(host, port, exercise=exercise)
    host_port = f"{receiver.address[0]}:{receiver.address[1]}"
    typer.echo(f"listening for DIS on UDP {host_port}", err=True)  # stderr: --json stays clean
    stop = {"flag": False}

    def _stop(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    entities: dict[tuple[int, int, int], tuple[EntityStateRecord, int]] = {}
    detonations: list = []
    t0 = time.monotonic()
    heard = 0
    try:
        while not stop["flag"]:
            left = None if duration is None else t0 + duration - time.monotonic()
            if left is not None and left <= 0:
                break
            receiver.wait(0.2 if left is None else min(0.2, left))
            for rec in receiver.poll():
                heard += 1
                if isinstance(rec, EntityStateRecord):
                    key = (rec.site, rec.application, rec.entity)
                    entities[key] = (rec, entities.get(key, (rec, 0))[1] + 1)
                else:
                    detonations.append(rec)
            if count is not None and heard >= count:
                break
    finally:
        receiver.close()
    summary = _summary(receiver, entities, detonations, time.monotonic() - t0)
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
        return
    console = Console()
    table = Table(title=f"DIS entities heard on {summary['address']}")
    for col in ("entity", "marking", "force_id", "entity_type", "lat_deg", "lon_deg", "alt_m"):
        table.add_column(col)
    table.add_column("updates", justify="right")
    for row in summary["entities"]:
        table.add_row(
            row["entity"],
            row["marking"],
            str(row["force_id"]),
            row["entity_type"],
            f"{row['lat_deg']:.6f}",
            f"{row['lon_deg']:.6f}",
            f"{row['alt_m']:.1f}",
            str(row["updates"]),
        )
    console.print(table)
    console.print(
        f"datagrams {summary['datagrams']}, PDUs {summary['pdus']}, "
        f"detonations {len(summary['detonations'])}, dropped {summary['dropped']}, "
        f"unsupported {summary['unsupported']}",
        highlight=False,
        markup=False,
    )
