"""Chaos suite options: ``pytest tests/chaos --chaos-seed N [--chaos-faults K]`` for longer runs.

CI runs the fixed default seed, so every run hits the same processes at the same moments.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the harness module beside this file

CHAOS_SEED = 9  # its first draw: SIGTERM to a worker after 3 episodes
CHAOS_FAULTS = 2


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("chaos")
    group.addoption(
        "--chaos-seed", type=int, default=CHAOS_SEED,
        help=f"Seed of the chaos suite's fault schedule (default {CHAOS_SEED}, what CI runs).",
    )  # fmt: skip
    group.addoption(
        "--chaos-faults", type=int, default=CHAOS_FAULTS,
        help=f"Process faults of the schedule (default {CHAOS_FAULTS}; each costs two runs).",
    )  # fmt: skip
    group.addoption(
        "--chaos-ray", action="store_true",
        help="Also kill a sweep on a local Ray with SIGKILL (starting Ray costs ~30 s).",
    )  # fmt: skip


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "fault" in metafunc.fixturenames:
        from harness import Fault, schedule

        seed = metafunc.config.getoption("--chaos-seed")
        n = metafunc.config.getoption("--chaos-faults")
        # The case first (kill -9 of the parent), then the seeded draws.
        faults = [Fault("parent", "SIGKILL", 2, 0.05), *schedule(seed, n - 1, TARGETS, 6)]
        metafunc.parametrize("fault", faults[:n], ids=[f.label() for f in faults[:n]])


TARGETS = ("parent", "worker", "forkserver")


def pytest_sessionfinish(session: pytest.Session) -> None:
    from harness import CPU

    if hasattr(session.config, "workeroutput"):  # an xdist worker: tests/conftest.py prints it
        session.config.workeroutput["chaos_cpu"] = dict(CPU)


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    from harness import CPU

    if CPU["runs"] and not hasattr(config, "workeroutput"):
        terminalreporter.write_line(
            f"chaos: {CPU['runs']} CLI runs, {CPU['cpu_s']:.1f} CPU-s in their processes "
            "(sampled every 20 ms)"
        )
