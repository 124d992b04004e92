"""Import layers of ``mjtestbed``: no import cycle, and no import from a higher layer.

Every ``import`` of every module counts: at module level, inside functions (a lazy import is
still a dependency), under ``if TYPE_CHECKING:`` (a cycle for a type checker is a cycle for a
reader), relative imports, and ``importlib.import_module``/``__import__`` of a literal name.
``from pkg import name`` depends on the module ``pkg.name`` when there is one, else on ``pkg``
(its ``__init__``); importing a submodule does not count as importing its parent package.

The layers, lowest first, are the folders: a group is a subpackage or a root module of
``mjtestbed``. A module may import its own group and any group of a lower layer; two groups of
one layer are independent (neither imports the other). A new subpackage or root module must be
placed here.
"""

from __future__ import annotations

import ast
import tomllib
from collections import deque
from dataclasses import dataclass
from pathlib import Path

LAYERS: list[tuple[str, tuple[str, ...]]] = [
    # leaves: import nothing from mjtestbed
    ("foundation", ("__init__", "errors", "enums", "paths")),
    # child processes and resources, paced collection, TOML in and out
    ("utilities", ("runtime",)),
    # the wire contract: the ICD's pydantic models (manifest, commands, events) and their codec
    ("contract", ("icd",)),
    # the models every subsystem builds on: terrain, the logistics state (supplies, energy)
    ("models", ("terrain", "logistics")),
    # subsystems over terrain and logistics: MuJoCo physics and the vehicle, line of sight,
    # UDP/DIS/event transport, the systems under test and their protocol, rerun recording
    # (and the viewer launcher of those recordings)
    ("subsystems", ("physics", "sensing", "transport", "sut", "recording")),
    # a world's vehicles (fleets, their spawn and mission rules) and resupply as physics
    ("fleet", ("fleet",)),
    # the kernel ticks the subsystems
    ("kernel", ("kernel",)),
    # consumers of the kernel: the 2-D twin, the gymnasium env, the experiments, the real-time
    # software-in-the-loop session
    ("consumers", ("twin", "envs", "experiments", "sil")),
    # ROS 2 output: bags of recordings (read back with the twin's sources) and the core of the
    # live bridge (a lockstep SUT)
    ("ros2", ("ros2",)),
    # campaigns search over experiments' episodes
    ("campaigns", ("campaigns",)),
    # the mjtestbed command line: one module per area, each registering its commands
    ("cli", ("cli",)),
    # python -m mjtestbed
    ("entry point", ("__main__",)),
]

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = ROOT / "mjtestbed"


@dataclass(frozen=True)
class Edge:
    """``src`` imports ``dst`` at ``path:line``."""

    src: str
    dst: str
    path: Path
    line: int


def modules(pkg_dir: Path, name: str) -> dict[str, Path]:
    """Dotted module name -> file for every ``.py`` under ``pkg_dir`` (package ``name``)."""
    out = {}
    for p in sorted(pkg_dir.rglob("*.py")):
        parts = [name, *p.relative_to(pkg_dir).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = p
    return out


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The module ``name`` names, or the nearest package above it that exists."""
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def import_edges(mods: dict[str, Path], name: str) -> list[Edge]:
    """Every import of a module of package ``name`` by a module of it (see the docstring)."""
    edges = []
    for mod, path in mods.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    base = ".".join([*up, base] if base else up)
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names
                ]
            elif (
                isinstance(node, ast.Call)
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
                and (
                    (isinstance(node.func, ast.Name) and node.func.id == "__import__")
                    or (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                )
            ):
                targets = [node.args[0].value]
            for t in targets:
                if t != name and not t.startswith(name + "."):
                    continue
                dst = _resolve(t, mods)
                if dst is not None and dst != mod:
                    edges.append(Edge(mod, dst, path, node.lineno))
    return edges


def cycles(edges: list[Edge]) -> list[list[str]]:
    """One shortest cycle (``[a, b, ..., a]``) per strongly connected component of the graph."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.src, set()).add(e.dst)
        graph.setdefault(e.dst, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[set[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm; the graph is ~200 modules deep at most
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    out = []
    for comp in comps:
        start = min(comp)
        prev: dict[str, str] = {}
        todo = deque([start])
        while todo:  # BFS back to start inside the component
            v = todo.popleft()
            if start in graph[v]:
                path = [v]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                out.append([start, *reversed(path[:-1]), start])
                break
            for w in sorted(graph[v] & comp):
                if w not in prev and w != start:
                    prev[w] = v
                    todo.append(w)
    return sorted(out)


def group_of(mod: str) -> str:
    """``mjtestbed.sil.session`` -> ``kernel``; ``mjtestbed`` -> ``__init__``."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def layer_violations(
    edges: list[Edge], layers: list[tuple[str, tuple[str, ...]]], root: Path
) -> list[str]:
    """One line per import from a higher layer or from another group of the same layer."""
    rank = {g: i for i, (_, groups) in enumerate(layers) for g in groups}
    out = []
    for e in edges:
        a, b = group_of(e.src), group_of(e.dst)
        if a == b:
            continue
        ra, rb = rank.get(a), rank.get(b)
        if ra is None or rb is None or rb < ra:
            continue  # an unplaced group fails test_every_group_has_a_layer
        kind = "a higher layer" if rb > ra else "another group of its own layer"
        out.append(
            f"{e.src} imports {e.dst} ({layers[rb][0]}: {kind}) at "
            f"{e.path.relative_to(root.parent)}:{e.line}"
        )
    return sorted(set(out))


def unplaced(mods: dict[str, Path], layers: list[tuple[str, tuple[str, ...]]]) -> list[str]:
    """Groups that are in no layer."""
    placed = {g for _, groups in layers for g in groups}
    return sorted({group_of(m) for m in mods} - placed)


# ---------------------------------------------------------------------------------------------
# the package
# ---------------------------------------------------------------------------------------------
MODS = modules(PACKAGE_DIR, "mjtestbed")
EDGES = import_edges(MODS, "mjtestbed")


def test_every_group_has_a_layer():
    missing = unplaced(MODS, LAYERS)
    assert not missing, f"place these in LAYERS of {__file__}: {', '.join(missing)}"
    groups = [g for _, gs in LAYERS for g in gs]
    assert len(groups) == len(set(groups)), "a group is listed in two layers"


def test_no_import_cycle():
    found = cycles(EDGES)
    assert not found, "import cycles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_no_import_from_a_higher_layer():
    bad = layer_violations(EDGES, LAYERS, PACKAGE_DIR)
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_every_package_ships_in_the_wheel():
    # pyproject lists the packages by hand: a subpackage left out imports here (editable
    # install) and is missing from the wheel
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    packages = {m for m, p in MODS.items() if p.name == "__init__.py"}
    assert not packages - listed, f"add to pyproject's packages: {sorted(packages - listed)}"


def test_the_graph_holds_the_imports_the_layers_rest_on():
    # the walk sees lazy imports, TYPE_CHECKING blocks and __import__ (else the rules above
    # would pass on an empty graph)
    pairs = {(group_of(e.src), group_of(e.dst)) for e in EDGES}
    assert {("kernel", "physics"), ("kernel", "recording"), ("twin", "kernel")} <= pairs
    assert ("cli", "campaigns") in pairs  # cli/__init__ registers campaign via __import__
    assert len(MODS) > 100 and len(EDGES) > 300


# ---------------------------------------------------------------------------------------------
# the checker on a tiny package with known faults
# ---------------------------------------------------------------------------------------------
def _package(tmp: Path, files: dict[str, str]) -> tuple[dict[str, Path], list[Edge]]:
    for rel, text in files.items():
        p = tmp / "pkg" / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    mods = modules(tmp / "pkg", "pkg")
    return mods, import_edges(mods, "pkg")


def test_checker_finds_cycles_and_upward_imports(tmp_path):
    mods, edges = _package(
        tmp_path,
        {
            "__init__.py": "",
            "low/__init__.py": "",
            "low/a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
            "    from pkg.high.b import B\n",
            "high/__init__.py": "from .b import B\n",
            "high/b.py": "def f():\n    from ..low import a\n\nclass B: ...\n",
            "high/c.py": "import importlib\nimportlib.import_module('pkg.side')\n",
            "side.py": "from pkg import high\n",
        },
    )
    layers = [("one", ("__init__", "low")), ("two", ("high", "side"))]
    # a -> b only under TYPE_CHECKING, b -> a only inside a function: still a cycle
    assert cycles(edges) == [["pkg.high.b", "pkg.low.a", "pkg.high.b"]]
    bad = layer_violations(edges, layers, tmp_path / "pkg")
    assert any(v.startswith("pkg.low.a imports pkg.high.b (two: a higher layer)") for v in bad)
    assert any(v.startswith("pkg.high.c imports pkg.side (two: another group") for v in bad)
    assert unplaced(mods, layers[:1]) == ["high", "side"]
