"""The command line as one tool: --version, shell completion, flags shown without a type,
NO_COLOR, --physics everywhere (old --backend with a deprecation line), --json on each command
that prints a result."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import typer
from typer.testing import CliRunner

from mjtestbed import __version__
from mjtestbed.cli import app

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "MUJOCO_GL": "disable", "PYTHONPATH": str(ROOT)}


def mjt(*args: str, env: dict[str, str] | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mjtestbed", *args], env=env or ENV, capture_output=True,
        text=True, timeout=180, check=False, **kw,
    )  # fmt: skip


def test_version():
    r = mjt("--version")
    assert r.returncode == 0 and r.stdout == f"mjtestbed {__version__}\n", r


def test_shell_completion_completes_commands_and_flags():
    # Completion keys on the program's name: run the CLI as the `mjtestbed` console script is.
    code = "import sys; sys.argv[0] = 'mjtestbed'; from mjtestbed.cli import main; main()"
    env = {**ENV, "_MJTESTBED_COMPLETE": "complete_bash", "COMP_CWORD": "3"}
    env["COMP_WORDS"] = "mjtestbed episode run --phy"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=60, check=False)  # fmt: skip
    assert r.returncode == 0 and r.stdout.split() == ["--physics"], r
    # the script is for the shell the command runs in (typer asks the process tree, so a
    # detached pytest, with no shell above it, would get "Shell not supported"): run it in bash
    # (a command after it, so that bash does not exec python in its place)
    script = subprocess.run(
        ["bash", "-c", f"{shlex.quote(sys.executable)} -m mjtestbed --show-completion; exit $?"],
        env=ENV, capture_output=True, text=True, timeout=180, check=False,
    )  # fmt: skip
    assert script.returncode == 0 and "complete -o default" in script.stdout, script


def _commands(group, path=()):
    for name, cmd in group.commands.items():
        yield (*path, name)
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, (*path, name))


def test_no_help_shows_a_flag_as_taking_a_value():
    runner = CliRunner()
    root = typer.main.get_command(app)
    for path in [(), *_commands(root)]:
        r = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "80", "NO_COLOR": "1"})
        assert r.exit_code == 0, (path, r.output)
        assert "<bool>" not in r.output, (path, r.output)


def test_no_color_means_no_escape_codes_at_all(tmp_path):
    env = {**ENV, "NO_COLOR": "1", "FORCE_COLOR": "1"}  # a terminal, as far as rich can tell
    for args in (["terrain", "analyze", "--preset", "small_test"], ["episode", "run", "--help"]):
        r = mjt(*args, env=env, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert "\x1b[" not in r.stdout + r.stderr, (args, (r.stdout + r.stderr)[:400])
    forced = mjt("terrain", "analyze", "--preset", "small_test", env={**ENV, "FORCE_COLOR": "1"})
    assert "\x1b[3m" in forced.stdout  # what NO_COLOR removes: the table title's italics


def test_physics_is_the_flag_and_backend_its_deprecated_spelling():
    new = mjt("episode", "run", "--seed", "3", "--physics", "kinematic", "--json")
    assert new.returncode == 0 and new.stderr == "", new.stderr
    old = mjt("episode", "run", "--seed", "3", "--backend", "kinematic", "--json")
    assert old.returncode == 0, old.stderr
    assert old.stdout == new.stdout  # the same episode
    assert old.stderr.splitlines() == [
        "warning: --backend is deprecated here (it names the physics): use --physics "
        "kinematic; --backend will be removed in the next release"
    ], old.stderr
    both = mjt("episode", "run", "--physics", "kinematic", "--backend", "mujoco")
    assert both.returncode == 2
    assert both.stderr.strip().splitlines()[-1] == (
        "error: --physics kinematic and --backend mujoco disagree: give --physics"
    )
    assert json.loads(new.stdout)["backend"] == "kinematic"


def test_json_on_terrain_generate_replay_and_inject(tmp_path):
    gen = mjt("terrain", "generate", "--preset", "small_test", "--out", str(tmp_path / "t.png"),
              "--json")  # fmt: skip
    assert gen.returncode == 0, gen.stderr
    doc = json.loads(gen.stdout)
    assert doc["path"] == str(tmp_path / "t.png") and doc["shape"] == [128, 128]
    assert Path(doc["sidecar"]).is_file()

    rrd = tmp_path / "e.rrd"
    run = mjt("episode", "run", "--seed", "3", "--physics", "kinematic", "--record", str(rrd))
    assert run.returncode == 0, run.stderr
    rep = mjt("replay", str(rrd), "--check", "--json")
    assert rep.returncode == 0, rep.stderr
    assert json.loads(rep.stdout) == {
        "path": str(rrd), "manifests": 256, "last_tick": 255, "complete": True
    }  # fmt: skip
    web = mjt("replay", str(rrd), "--web", "--json")
    assert web.returncode == 2 and "--json and --web both use stdout" in web.stderr

    dry = mjt("inject", "--dry-run", "--json", "--duration", "30", "--seed", "4")
    assert dry.returncode == 0, dry.stderr
    events = json.loads(dry.stdout)["events"]
    lines = mjt("inject", "--dry-run", "--duration", "30", "--seed", "4").stdout.splitlines()
    assert events == [json.loads(ln) for ln in lines] and events, dry.stdout


def _leaves(group, path=()):
    for name, cmd in group.commands.items():
        if hasattr(cmd, "commands"):
            yield from _leaves(cmd, (*path, name))
        else:
            yield (*path, name), cmd


def _says_its_default(p) -> bool:
    """Typer shows ``[default: X]`` (a flag with a --no- twin included), or the help says it."""
    if p.show_default is not False and p.default not in (None, "", (), []):
        return True
    return "default" in (p.help or "").lower()


def test_every_command_shows_an_example_and_every_option_its_default():
    runner = CliRunner()
    leaves = list(_leaves(typer.main.get_command(app)))
    assert len(leaves) > 20
    for path, cmd in leaves:
        r = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "80"})
        out = " ".join(r.output.replace("│", " ").split())
        assert "Example: mjtestbed " + " ".join(path) + " " in out, (path, r.output[-400:])
        silent = [
            p.opts[0]
            for p in cmd.params
            if p.param_type_name == "option"
            and not (p.hidden or p.required or (p.is_flag and not p.secondary_opts))
            and not _says_its_default(p)
        ]
        assert not silent, f"mjtestbed {' '.join(path)}: say the default of {silent} in its help"
    text = runner.invoke(app, ["terrain", "analyze", "--help"], env={"COLUMNS": "200"}).output
    assert all(name in text for name in ("high_relief", "rolling", "small_test")), text


def test_help_defaults_counted_or_read_where_they_are_resolved():
    from mjtestbed.cli.inject import SHIPPED
    from mjtestbed.experiments.runner import default_workers
    from mjtestbed.transport.events import InjectorConfig

    root = typer.main.get_command(app)
    for path in (("experiment", "b"), ("campaign", "run"), ("validate", "twin")):
        cmd = root
        for name in path:
            cmd = cmd.commands[name]
        (workers,) = (p for p in cmd.params if p.name == "workers")
        assert f"the CPUs available, {default_workers()} here" in workers.help, path
    shipped = InjectorConfig.from_toml()  # what inject runs without --config
    assert (SHIPPED["seed"], SHIPPED["duration_s"], SHIPPED["random"]["rate_hz"]) == (
        shipped.seed, shipped.duration_s, shipped.random.rate_hz
    )  # fmt: skip
    assert (SHIPPED["endpoint"], SHIPPED["wait_subscribers"], SHIPPED["wait_timeout_s"]) == (
        shipped.endpoint, shipped.wait_subscribers, shipped.wait_timeout_s
    )  # fmt: skip


def test_help_texts_lose_nothing_to_rich_markup():
    # Typer renders help as Rich markup: "[default: x]" or "[vehicle]" would vanish from it.
    from rich.markup import render

    def walk(cmd, path=()):
        yield path, cmd
        for name, sub in getattr(cmd, "commands", {}).items():
            yield from walk(sub, (*path, name))

    for path, cmd in walk(typer.main.get_command(app)):
        for text in (cmd.help, cmd.epilog, *(getattr(p, "help", None) for p in cmd.params)):
            if text:
                assert render(text).plain == text.replace("\\[", "["), (path, text)
