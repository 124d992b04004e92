"""Suite-wide policy: how tests are shared between pytest-xdist workers (``make pytest`` runs 2).

Each test file is one work unit (``--dist loadgroup`` with the file as the default group), so a
module- or session-scoped fixture is built once, on one worker, as in a serial run. Folders whose
files share a cost that only the first user pays (MuJoCo Warp's kernel compile) are one unit.
A test may name its own group with ``@pytest.mark.xdist_group("name")``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
SHARED_UNITS = {
    "batch": "tests/batch",  # Warp compiles its kernels once per process (~50 s): one worker
}


def _unit(path: Path) -> str:
    rel = path.resolve().relative_to(TESTS)
    return SHARED_UNITS.get(rel.parts[0], f"tests/{rel.as_posix()}")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        inside = item.path.resolve().is_relative_to(TESTS)
        if inside and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(_unit(item.path)))


# The chaos suite's summary line (CPU seconds of its CLI runs) under xdist: each worker hands
# its figures over (tests/chaos/conftest.py) and the controller, which collects nothing, adds
# them up here and prints the same line a serial run prints.
_CHAOS_CPU = {"runs": 0, "cpu_s": 0.0}


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error) -> None:
    got = getattr(node, "workeroutput", {}).get("chaos_cpu")
    if got:
        _CHAOS_CPU["runs"] += got["runs"]
        _CHAOS_CPU["cpu_s"] += got["cpu_s"]


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    if _CHAOS_CPU["runs"]:
        terminalreporter.write_line(
            f"chaos: {_CHAOS_CPU['runs']} CLI runs, {_CHAOS_CPU['cpu_s']:.1f} CPU-s in their "
            "processes (sampled every 20 ms)"
        )
