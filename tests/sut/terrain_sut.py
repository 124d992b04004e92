"""A lockstep SUT that stands still and keeps the terrain classes up to date.

It applies every observation's ``reclassified`` cells to the classes of its ``episode_start``
and, at each ``episode_end``, writes to OUT (JSON): the revisions it was told, the manifests'
``terrain_revision`` and the SHA-256 of its classes.

    python terrain_sut.py OUT ENDPOINT
"""

import hashlib
import json
import sys

import zmq


def main(out, endpoint):
    sock = zmq.Context().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 1000)
    sock.connect(endpoint)
    send = lambda msg: sock.send(json.dumps(msg).encode())  # noqa: E731
    send({"type": "hello", "protocol": "mjtestbed-lockstep/1", "sut_name": "terrain"})
    classes, told, seen = None, [], []
    while True:
        frames = sock.recv_multipart()
        msg = json.loads(frames[0])
        if msg["type"] == "episode_start":
            names = [name for name, _ in msg["terrain"]["frames"]]
            classes = bytearray(frames[1 + names.index("classes")])
            entity, told, seen = msg["entity_id"], [], []
            send({"type": "ready", "episode": msg["episode"]})
        elif msg["type"] == "observation":
            re = msg.get("reclassified")
            if re is not None:
                for cell, cls in zip(re["cells"], re["classes"], strict=True):
                    classes[cell] = cls
                told.append([re["tick"], re["revision"], len(re["cells"])])
            seen.append(msg["manifest"]["environment"].get("terrain_revision"))
            command = {"schema_version": "1.1", "scenario_id": msg["manifest"]["scenario_id"],
                       "tick": msg["tick"], "sim_time_s": msg["sim_time_s"],
                       "entity_id": entity, "speed_mps": 0.0, "yaw_rate_rps": 0.0}  # fmt: skip
            send({"type": "command", "episode": msg["episode"], "command": command})
        elif msg["type"] == "episode_end":
            digest = hashlib.sha256(bytes(classes)).hexdigest()
            with open(out, "w") as f:
                json.dump({"told": told, "seen": seen, "classes_sha256": digest}, f)
        elif msg["type"] in ("shutdown", "reject"):
            return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
