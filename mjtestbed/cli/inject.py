"""``mjtestbed inject``: publish seeded random or scripted events over ZeroMQ."""

from __future__ import annotations

import json
import time
import tomllib
from importlib.resources import files
from pathlib import Path
from typing import Any

import typer

from mjtestbed.errors import ConfigError


def _shipped() -> dict[str, Any]:
    """The shipped random process, ``--config``'s default (``InjectorConfig.from_toml()`` reads
    ``transport.events.DEFAULT_INJECT_FILE``): the defaults the help names. Read as TOML here;
    the config model would import ZeroMQ into every command's start-up."""
    path = files("mjtestbed").joinpath("logistics", "data", "inject_random.toml")
    return tomllib.loads(path.read_text(encoding="utf-8"))


SHIPPED = _shipped()
"""The shipped injector config's values (``inject_random.toml``)."""


def _default(key: str, value: Any) -> str:
    """``(default: the config's KEY, VALUE in the shipped one)`` of a flag that overrides it."""
    return f"(default: the config's {key}, {value} in the shipped one)"


_CONFIG = typer.Option(
    None,
    "--config",
    help="Injector TOML: top-level keys and a 'random' table, or 'events' entries for a "
    "scripted timeline. Default: the shipped random process.",
)


def inject(
    config: Path | None = _CONFIG,
    seed: int | None = typer.Option(
        None,
        "--seed",
        min=0,
        help=f"Seed of the random process {_default('seed', SHIPPED['seed'])}.",
    ),
    rate: float | None = typer.Option(
        None,
        "--rate",
        min=0.0,
        help="Random mode: mean events per simulated second, Hz "
        f"{_default('random.rate_hz', SHIPPED['random']['rate_hz'])}.",
    ),
    duration: float | None = typer.Option(
        None,
        "--duration",
        min=0.0,
        help="Simulated span covered (s); also the run time "
        f"{_default('duration_s', SHIPPED['duration_s'])}.",
    ),
    endpoint: str | None = typer.Option(
        None,
        "--endpoint",
        help=f"Bind address, port * = any free {_default('endpoint', SHIPPED['endpoint'])}.",
    ),
    burst: bool = typer.Option(
        False, "--burst", help="Publish everything right after the handshake, not at tick times."
    ),
    wait_subscribers: int | None = typer.Option(
        None,
        "--wait-subscribers",
        min=0,
        help="Subscribers to wait for, 0: a warm-up sleep "
        f"{_default('wait_subscribers', SHIPPED['wait_subscribers'])}.",
    ),
    wait_timeout: float | None = typer.Option(
        None,
        "--wait-timeout",
        min=0.0,
        help=f"Longest handshake wait, s {_default('wait_timeout_s', SHIPPED['wait_timeout_s'])}.",
    ),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="Print the events as JSON lines and exit; no socket."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="Do not echo events to stdout."),
    as_json: bool = typer.Option(
        False,
        "--json",
        help="Print one JSON object on stdout instead of the event lines: the summary, or with "
        "--dry-run the events.",
    ),
) -> None:
    """Publish ENVIRONMENT_UPDATE / THREAT_VECTOR events on a ZeroMQ PUB socket.

    Each published event is echoed to stdout as one JSON line; the bound endpoint and
    progress go to stderr. The same config and seed always give the same events.
    """
    from mjtestbed.transport.events import EventInjector, InjectorConfig, generate_events

    cfg = InjectorConfig.from_toml(config)
    update: dict[str, object] = {}
    if seed is not None:
        update["seed"] = seed
    if duration is not None:
        if duration <= 0:
            raise ConfigError(f"--duration={duration} must be > 0")
        update["duration_s"] = duration
    if endpoint is not None:
        update["endpoint"] = endpoint
    if burst:
        update["pace"] = "burst"
    if wait_subscribers is not None:
        update["wait_subscribers"] = wait_subscribers
    if wait_timeout is not None:
        if wait_timeout <= 0:
            raise ConfigError(f"--wait-timeout={wait_timeout} must be > 0")
        update["wait_timeout_s"] = wait_timeout
    if rate is not None:
        if cfg.resolved_mode != "random":
            raise ConfigError("--rate applies to the random process; this config is a timeline")
        update["random"] = cfg.random.model_copy(update={"rate_hz": rate})
    cfg = InjectorConfig.model_validate({**cfg.model_dump(), **update})

    events = generate_events(cfg)
    if dry_run:
        if as_json:
            objs = [json.loads(ev.to_json()) for ev in events]
            typer.echo(json.dumps({"mode": cfg.resolved_mode, "events": objs}))
            return
        for ev in events:
            typer.echo(ev.to_json())
        return

    with EventInjector(cfg.endpoint) as inj:
        typer.echo(f"inject: bound {inj.endpoint}", err=True)
        if cfg.wait_subscribers > 0:
            typer.echo(f"inject: waiting for {cfg.wait_subscribers} subscriber(s)", err=True)
            got = inj.wait_for_subscribers(cfg.wait_subscribers, cfg.wait_timeout_s)
            if got < cfg.wait_subscribers:
                typer.echo(
                    f"inject: warning: {got} of {cfg.wait_subscribers} subscriber(s) ready after "
                    f"{cfg.wait_timeout_s:g} s; publishing anyway (late joiners miss events)",
                    err=True,
                )
        else:
            time.sleep(cfg.warmup_s)
        typer.echo(
            f"inject: publishing {len(events)} {cfg.resolved_mode} event(s), pace {cfg.pace}",
            err=True,
        )
        echo = None if quiet or as_json else (lambda ev: typer.echo(ev.to_json()))
        until = cfg.duration_s if cfg.pace == "realtime" else None
        try:
            n = inj.run(
                events,
                tick_hz=cfg.tick_hz,
                pace=cfg.pace,
                lead_ticks=cfg.lead_ticks,
                until_s=until,
                on_publish=echo,
            )
        except KeyboardInterrupt:
            typer.echo(f"inject: interrupted after {inj.published} event(s)", err=True)
            raise typer.Exit(130) from None
        typer.echo(f"inject: published {n} event(s)", err=True)
    if as_json:
        summary = {"endpoint": inj.endpoint, "mode": cfg.resolved_mode, "pace": cfg.pace}
        typer.echo(json.dumps({**summary, "events": len(events), "published": n}))
