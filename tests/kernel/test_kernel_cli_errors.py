"""User errors of `episode run`, `twin --config`, `sil` and `replay` as a user meets them: real
subprocesses, one clear line on stderr and exit code 2, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

MJT = [sys.executable, "-m", "mjtestbed"]
ENV = dict(os.environ, MUJOCO_GL="disable", COLUMNS="100")


def mjt(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*MJT, *args], capture_output=True, text=True, timeout=120, env=env or ENV
    )


def one_line_error(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    return " ".join(r.stderr.split())  # rich may wrap the line


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("vehicle.max_speed_mps=Infinity", "vehicle.max_speed_mps=inf is not a finite number"),
        ("vehicle.max_speed_mps=inf", "vehicle.max_speed_mps=inf is not a finite number"),
        ("logistics.interdiction_rate=nan", "logistics.interdiction_rate=nan is not a finite"),
        ("vehicle.max_speed_mps=1e300", "less than or equal to 30"),
    ],
)
def test_episode_run_refuses_non_finite_overrides(override, expected):
    err = one_line_error(mjt("episode", "run", "--physics", "kinematic", "--set", override))
    assert expected in err


def test_episode_run_refuses_inf_in_a_toml_config(tmp_path):
    cfg = tmp_path / "inf.toml"
    cfg.write_text('[terrain]\npreset = "rolling"\n[vehicle]\nmax_speed_mps = inf\n')
    err = one_line_error(mjt("episode", "run", "--physics", "kinematic", "--config", str(cfg)))
    assert "vehicle.max_speed_mps=inf is not a finite number" in err


def test_twin_config_shares_the_set_parsing(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('backend = "kinematic"\n[terrain]\npreset = "rolling"\nsize = 81\n')
    r = mjt(
        "twin", "--config", str(cfg), "--out", str(tmp_path / "o"),
        "--set", "logistics.interdiction_rate=nan",
    )  # fmt: skip
    assert "logistics.interdiction_rate=nan is not a finite number" in one_line_error(r)


def test_sil_refuses_more_physical_followers_than_followers():
    err = one_line_error(mjt("sil", "--physical", "5", "--entities", "2", "--duration", "1"))
    assert "--physical 5 is more than the 1 follower(s) of --entities 2" in err


@pytest.mark.parametrize("content", [b"", b"hello\n", bytes(range(256)) * 2])
def test_replay_check_refuses_a_file_that_is_not_a_recording(tmp_path, content):
    bad = tmp_path / "garbage.rrd"
    bad.write_bytes(content)
    err = one_line_error(mjt("replay", str(bad), "--check"))
    assert "is not a rerun .rrd file" in err


def test_replay_check_quotes_rerun_when_an_rrd_header_hides_garbage(tmp_path):
    bad = tmp_path / "fake.rrd"
    bad.write_bytes(b"RRF2" + b"\x00\xff" * 40)
    assert "fails `rerun rrd verify`" in one_line_error(mjt("replay", str(bad), "--check"))


@pytest.fixture
def small_rrd(tmp_path):
    path = tmp_path / "small.rrd"
    code = (
        "import sys, rerun as rr; rr.init('t'); rr.save(sys.argv[1]); "
        "rr.log('a', rr.TextDocument('x'))"
    )
    subprocess.run([sys.executable, "-c", code, str(path)], check=True, timeout=60, env=ENV)
    return path


def test_replay_without_a_display_prints_a_hint(tmp_path, small_rrd):
    env = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(XDG_CONFIG_HOME=str(tmp_path), XDG_DATA_HOME=str(tmp_path))
    r = mjt("replay", str(small_rrd), env=env)
    assert r.returncode == 0, r.stderr
    err = " ".join(r.stderr.split())
    assert "verified, 0 manifests" in err
    assert "no display" in err and f"use `rerun {small_rrd}`" in err and "--check" in err
    # --check opens no viewer, so it needs no hint
    r = mjt("replay", str(small_rrd), "--check", env=env)
    assert r.returncode == 0 and "no display" not in r.stderr


def test_help_is_plain_text_with_one_line_per_command():
    root = mjt("--help")
    assert root.returncode == 0 and "``" not in root.stdout
    rows = [ln for ln in root.stdout.splitlines() if ln.startswith("│ ")]
    names = [ln[2:].split(" ", 1)[0] for ln in rows]
    assert "twin" in names and "replay" in names
    # a description that wraps leaves rows without a command name (continuation lines)
    commands = rows[rows.index(next(r for r in rows if r.startswith("│ listen"))) :]
    assert all(r[2] != " " for r in commands), "\n".join(commands)
    replay = mjt("replay", "--help")
    assert replay.returncode == 0 and "``" not in replay.stdout
    assert "rerun FILE" in replay.stdout
