"""DIS bridge: what the DIS rules save and what the bridge costs per tick.

Run: ``.venv/bin/python benchmarks/dis_bridge.py [--entities N] [--ticks T] [--foreign F]``

It runs the shipped supply run on the kinematic backend with a convoy of N vehicles for T ticks
(10 Hz) and, in the same process:

* times the plain kernel tick (the reference);
* feeds every manifest to an :class:`EntityStateSender` sending to a loopback socket and prints
  the PDUs sent by reason against one PDU per vehicle per tick (what the heartbeat and the
  1 m / 3° thresholds save), and the sender's time per tick as a ratio of the kernel tick;
* feeds F foreign entities' Entity State PDUs (one heartbeat each per tick) through the
  receiver and puts them in the manifest (``augment``), timing that per tick too.
"""

from __future__ import annotations

import argparse
import socket
import time

import numpy as np

from mjtestbed.kernel import EnvironmentLogicKernel, load_config
from mjtestbed.terrain.geo import georeference_for
from mjtestbed.transport.dis import DisBridge, DisSettings, EntityStateSender
from mjtestbed.transport.dis_pdu import DisEntityType, encode_entity_state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--entities", type=int, default=20)
    ap.add_argument("--ticks", type=int, default=600)
    ap.add_argument("--foreign", type=int, default=50)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config(None).override(
        {"backend": "kinematic", "entities": args.entities, "mission.max_ticks": args.ticks}
    )
    kernel = EnvironmentLogicKernel(cfg, args.seed, stop_at_outcome=False)
    manifests = [kernel.reset()]
    t0 = time.perf_counter()
    for _ in range(args.ticks):
        manifests.append(kernel.step().manifest)
    kernel_s = (time.perf_counter() - t0) / args.ticks
    geo = georeference_for(kernel.scenario.heightmap, cfg.terrain.geo)
    kernel.close()

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sender = EntityStateSender(DisSettings(), geo, [sink.getsockname()])
    t0 = time.perf_counter()
    for m in manifests:
        sender.update(m)
    send_s = (time.perf_counter() - t0) / len(manifests)
    st = sender.stats.as_dict()

    bridge = DisBridge(DisSettings(), geo, listen="127.0.0.1:0")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = kernel.scenario.heightmap.extent_m
    z = float(kernel.scenario.heightmap.valid_range_m[0]) + 1.0
    world = np.column_stack(
        [rng.uniform(x0, x1, args.foreign), rng.uniform(y0, y1, args.foreign),
         np.full(args.foreign, z)]
    )  # fmt: skip
    ecef = geo.world_to_ecef(world)
    pdus = [
        encode_entity_state(
            exercise=1,
            site=9,
            application=9,
            entity=i + 1,
            force_id=2,
            entity_type=DisEntityType(category=1),
            location_ecef_m=ecef[i],
            velocity_ecef_mps=np.zeros(3),
            euler_rad=(0.0, 0.0, 0.0),
            appearance=0,
            marking=f"red-{i}",
            timestamp=0,
        )
        for i in range(args.foreign)
    ]
    n_in = min(len(manifests), 100)
    t_in = 0.0
    shown = 0
    for k, m in enumerate(manifests[:n_in]):
        for p in pdus:
            tx.sendto(p, bridge.receiver.address)
        time.sleep(0.002)
        t0 = time.perf_counter()
        bridge.events(k)
        shown = len(bridge.augment(m).entities) - len(m.entities)
        t_in += time.perf_counter() - t0
    in_s = t_in / n_in
    every_tick = st["entity_ticks"]
    print(
        f"kinematic kernel, {args.entities} vehicles, {args.ticks} ticks at 10 Hz, seed {args.seed}"
    )
    print(f"  kernel tick (reference)         {kernel_s * 1e3:8.3f} ms")
    print(f"  Entity State PDUs sent          {st['pdus_sent']:8d}  by reason {st['by_reason']}")
    print(f"  one PDU per vehicle per tick    {every_tick:8d}")
    print(f"  saved by heartbeat + thresholds {st['saved']:8d}  ({st['saved_share']:.1%})")
    print(f"  sender per tick                 {send_s * 1e3:8.3f} ms  "
          f"({send_s / kernel_s:.2f} x kernel tick)")  # fmt: skip
    print(f"  {args.foreign} foreign entities in, per tick {in_s * 1e3:8.3f} ms  "
          f"({in_s / kernel_s:.2f} x kernel tick; {shown} in the manifest)")  # fmt: skip
    for closable in (sender, bridge, sink, tx):
        closable.close()


if __name__ == "__main__":
    main()
