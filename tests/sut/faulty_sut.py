"""A lockstep SUT that misbehaves on purpose in episode 0 and drives like ``direct`` after.

    python faulty_sut.py MODE ENDPOINT

Modes: ``direct`` (no fault), ``late`` (sleeps past the deadline at tick 20), ``wrong_tick``
(answers tick 20 with tick 19), ``malformed`` (answers tick 20 with junk), ``spam`` (sends 10,000
malformed frames at tick 20), ``exit`` (exits at tick 20), ``kill`` (SIGKILLs itself at tick 20),
``silent`` (connects but never says hello), ``old_protocol`` (says hello with protocol 0),
``junk_hello`` (its first frame is not JSON), ``slow_start`` (sleeps before its ready in episode
0), ``wrong_scenario``, ``wrong_time``, ``no_version`` (answer tick 20 with another
``scenario_id``, a ``sim_time_s`` 0.1 s off, no ``schema_version``), ``slow_every`` (sleeps
``$FAULTY_SUT_SLEEP_S`` before every command, no fault).

On ``reject`` it writes the reason to the file ``$FAULTY_SUT_LOG`` (when set) and exits 2.
"""

import json
import os
import signal
import sys
import time
from pathlib import Path

import zmq

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bridge" / "clients" / "python"))
from sut_client import PROTOCOL, Direct

FAULT_TICK = 20
JUNK = [
    b"",
    b"{",
    b"not json",
    b"\xff\xfe\x00",
    b"[]",
    b'{"type":"bogus"}',
    b'{"type":"command","episode":"zero"}',
    b'{"type":"command","episode":0,"command":{"tick":-1}}',
    b'{"type":"ready"}',
    b'{"type":"command","episode":0,"command":{"speed_mps":1e999}}',
]


def main(mode, endpoint):
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 2000)
    sock.connect(endpoint)
    if mode == "silent":
        time.sleep(60)
        return 0
    protocol = "mjtestbed-lockstep/0" if mode == "old_protocol" else PROTOCOL
    hello = {"type": "hello", "protocol": protocol, "sut_name": "direct"}
    sock.send(b"hello?" if mode == "junk_hello" else json.dumps(hello).encode())
    driver = None
    while True:
        frames = sock.recv_multipart()
        msg = json.loads(frames[0])
        if msg["type"] == "episode_start":
            driver = Direct(msg)
            if mode == "slow_start" and msg["episode"] == 0:
                time.sleep(float(os.environ.get("FAULTY_SUT_SLEEP_S", "1.0")))
            sock.send(json.dumps({"type": "ready", "episode": msg["episode"]}).encode())
        elif msg["type"] == "observation":
            cmd = driver.command(msg)
            if mode == "slow_every":
                time.sleep(float(os.environ.get("FAULTY_SUT_SLEEP_S", "0.003")))
            if msg["episode"] == 0 and msg["tick"] == FAULT_TICK:
                if mode == "late":
                    time.sleep(float(os.environ.get("FAULTY_SUT_SLEEP_S", "1.0")))
                elif mode == "wrong_tick":
                    cmd["tick"] -= 1
                elif mode == "malformed":
                    sock.send(b'{"type":"command","episode":0,"command":')
                    continue
                elif mode == "spam":
                    for i in range(10_000):
                        sock.send(JUNK[i % len(JUNK)])
                    continue
                elif mode == "wrong_scenario":
                    cmd["scenario_id"] = "someone_else"
                elif mode == "wrong_time":
                    cmd["sim_time_s"] += 0.1
                elif mode == "no_version":
                    del cmd["schema_version"]
                elif mode == "exit":
                    return 3
                elif mode == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
            reply = {"type": "command", "episode": msg["episode"], "command": cmd}
            sock.send(json.dumps(reply).encode())
        elif msg["type"] == "reject":
            if os.environ.get("FAULTY_SUT_LOG"):
                Path(os.environ["FAULTY_SUT_LOG"]).write_text(msg["reason"])
            return 2
        elif msg["type"] == "shutdown":
            return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
