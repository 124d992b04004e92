#!/usr/bin/env python3
"""Reference lockstep SUT client in plain Python: pyzmq and the standard library only.

It implements the testbed's built-in ``direct`` SUT (drive a straight line to the goal with
pure pursuit, ask for resupply below the testbed's threshold) from ``bridge/README.md`` alone,
so the episodes it drives give the same summaries as ``--sut direct``, byte for byte.

    python sut_client.py tcp://127.0.0.1:5600
    python sut_client.py --fleet tcp://127.0.0.1:5600   # protocol 2: every unit it is given

With ``--fleet`` it speaks ``mjtestbed-lockstep/2``: one ``fleet_observation`` a tick holds
every unit it commands, and one ``fleet_command`` answers for all (each unit driven as
``direct``, from its own start to its own goal).

With ``--logistics`` (implies ``--fleet``) it is also the episode's logistics planner
(``resupply.planner = "external"``): it reads each observation's ``logistics`` view and
answers with the orders of the built-in ``nearest``, so the episodes give the same summaries
as ``resupply.planner = "nearest"``, byte for byte.

    python sut_client.py --logistics tcp://127.0.0.1:5600
"""

import json
import math
import sys

import zmq

PROTOCOL = "mjtestbed-lockstep/1"
PROTOCOL_FLEET = "mjtestbed-lockstep/2"
LOOKAHEAD_M = 4.0
YAW_GAIN = 2.0
TURN_IN_PLACE_RAD = math.radians(35)


def wrap(a):
    """Angle to [-pi, pi) (Python's float modulo: the result has the divisor's sign)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def yaw_of(q):
    """Heading about +z of a (w, x, y, z) quaternion, rad."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Direct:
    """Pure pursuit along the straight segment start -> goal."""

    def __init__(self, start):
        self.start = start
        self.route = [tuple(start["start_xy"]), tuple(start["goal_xy"])]
        (x0, y0), (x1, y1) = self.route
        self.s = [0.0, math.hypot(x1 - x0, y1 - y0)]
        self.idx = 0

    def steer(self, x, y, yaw):
        st, pts = self.start, self.route
        window = pts[self.idx : min(len(pts), self.idx + 60)]
        d2 = [(px - x) * (px - x) + (py - y) * (py - y) for px, py in window]
        self.idx += d2.index(min(d2))  # the first closest point, as numpy's argmin
        target = self.s[self.idx] + LOOKAHEAD_M
        j = next((i for i, s in enumerate(self.s) if s >= target), len(self.s))
        tx, ty = pts[min(j, len(pts) - 1)]
        gx, gy = pts[-1]
        err = wrap(math.atan2(ty - y, tx - x) - yaw)
        max_yaw = st["max_yaw_rate_rps"]
        yaw_rate = max(-max_yaw, min(max_yaw, YAW_GAIN * err))
        dist_goal = math.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
        speed = st["max_speed_mps"] * max(0.0, math.cos(err)) ** 2
        if abs(err) > TURN_IN_PLACE_RAD:
            speed = 0.0  # turn on the spot rather than drive wide
        speed = min(speed, st["max_speed_mps"] * max(0.25, dist_goal / (3.0 * st["goal_radius_m"])))
        return speed, yaw_rate

    def command(self, obs, tel=None):
        st = self.start
        fuel, status = 100.0, "NOMINAL"
        for ent in obs["manifest"]["entities"]:
            if ent["id"] == st["entity_id"]:
                fuel, status = ent.get("fuel_pct", 100.0), ent.get("status", "NOMINAL")
        speed, yaw_rate, request = 0.0, 0.0, False
        if status != "DISABLED":
            tel = obs["telemetry"] if tel is None else tel
            x, y = tel["position_m"][0], tel["position_m"][1]
            speed, yaw_rate = self.steer(x, y, yaw_of(tel["quat_wxyz"]))
            request = fuel < st["request_pct"] and status != "RESUPPLYING"
        return {
            "schema_version": obs["manifest"]["schema_version"],
            "scenario_id": st["scenario_id"],
            "tick": obs["tick"],
            "sim_time_s": obs["sim_time_s"],
            "entity_id": st["entity_id"],
            "speed_mps": speed,
            "yaw_rate_rps": yaw_rate,
            "request_resupply": request,
        }


def unit_drivers(start):
    """One Direct driver per unit of a fleet_episode_start (each unit's start and goal)."""
    drivers = {}
    for unit in start["units"]:
        own = dict(start, entity_id=unit["entity_id"], start_xy=unit["start_xy"],
                   goal_xy=unit["goal_xy"], request_pct=unit["request_pct"])  # fmt: skip
        drivers[unit["entity_id"]] = Direct(own)
    return drivers


FREE_STATES = ("idle", "homebound", "moving", "held")
NO_TANKER = "no tanker free with cargo and a route to it"


def d2(a, b):
    dx, dy = a[0] - b[0], a[1] - b[1]
    return dx * dx + dy * dy


def nearest_orders(view):
    """The built-in ``nearest``: each waiting request, oldest first, gets the free tanker with
    cargo nearest to the unit (squared distance, ties in fleet order), not one already taken
    this tick or refused for it before; with none, a denial."""
    orders, taken = [], set()
    for req in view["requests"]:
        rx, ry = req["position_xy"]
        free = [t for t in view["tankers"]
                if t["state"] in FREE_STATES and not t["lost"] and not t["disabled"]
                and t["cargo_pct"] > 0.0 and t["id"] not in taken
                and t["id"] not in req["refused_tankers"]]  # fmt: skip
        free.sort(key=lambda t: d2(t["position_xy"], (rx, ry)))
        if free:
            taken.add(free[0]["id"])
            orders.append({"op": "dispatch", "tanker": free[0]["id"], "customer": req["customer"]})
        else:
            orders.append({"op": "deny", "customer": req["customer"], "reason": NO_TANKER})
    return orders


def main(endpoint, fleet=False, logistics=False):
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 1000)
    sock.connect(endpoint)
    send = lambda msg: sock.send(json.dumps(msg, separators=(",", ":")).encode())  # noqa: E731
    send({"type": "hello", "protocol": PROTOCOL_FLEET if fleet else PROTOCOL, "sut_name": "direct"})
    driver = drivers = None
    while True:
        frames = sock.recv_multipart()
        msg = json.loads(frames[0])
        kind = msg["type"]
        if kind == "episode_start":  # frames[1:] hold the terrain; a straight line needs none
            driver = Direct(msg)
            send({"type": "ready", "episode": msg["episode"]})
        elif kind == "fleet_episode_start":
            drivers = unit_drivers(msg)
            send({"type": "ready", "episode": msg["episode"]})
        elif kind == "observation":
            send({"type": "command", "episode": msg["episode"], "command": driver.command(msg)})
        elif kind == "fleet_observation":
            commands = [drivers[u["entity_id"]].command(msg, u["telemetry"]) for u in msg["units"]]
            reply = {"type": "fleet_command", "episode": msg["episode"], "commands": commands}
            if logistics and msg.get("logistics") is not None:
                reply["orders"] = nearest_orders(msg["logistics"])
            send(reply)
        elif kind == "shutdown":
            return 0
        elif kind == "reject":
            print(f"rejected: {msg['reason']}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    flags = {a for a in sys.argv[1:] if a.startswith("--")}
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) != 1 or flags - {"--fleet", "--logistics"}:
        sys.exit("usage: sut_client.py [--fleet | --logistics] ENDPOINT")
    plans = "--logistics" in flags
    sys.exit(main(args[0], fleet=plans or "--fleet" in flags, logistics=plans))
