"""``mjtestbed listen``: validate a ScenarioManifest stream on UDP and print a verdict.

Fragmented manifests (ICD 1.1) are reassembled; by default the fast codec
(:mod:`mjtestbed.icd.fast`) validates them, ``--codec pydantic`` uses the reference models.
"""

from __future__ import annotations

import gc
import json
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import typer

from mjtestbed.errors import ConfigError
from mjtestbed.icd import DropReason, ScenarioManifest
from mjtestbed.icd import fast as icd_fast
from mjtestbed.runtime.resources import prepare_output
from mjtestbed.runtime.slack_gc import SlackCollector
from mjtestbed.transport.arrivals import ArrivalClock
from mjtestbed.transport.udp import DEFAULT_HOST, MANIFEST_PORT, ManifestReceiver


@dataclass
class StreamSummary:
    """What a listener saw: counts, rate, entity counts, tick continuity, invalid datagrams."""

    manifests: int = 0
    first_s: float | None = None
    last_s: float | None = None
    entities_min: int | None = None
    entities_max: int | None = None
    entities_last: int | None = None
    scenario_ids: list[str] = field(default_factory=list)
    last_tick: dict[str, int] = field(default_factory=dict)
    tick_gaps: int = 0
    ticks_missing: int = 0
    ticks_out_of_order: int = 0

    def add(self, msg: Any, t: float) -> None:
        """Account for one valid manifest that arrived at monotonic time ``t``."""
        self.manifests += 1
        self.first_s = t if self.first_s is None else self.first_s
        self.last_s = t
        n = len(msg.entities)
        self.entities_last = n
        self.entities_min = n if self.entities_min is None else min(self.entities_min, n)
        self.entities_max = n if self.entities_max is None else max(self.entities_max, n)
        sid = msg.scenario_id
        prev = self.last_tick.get(sid)
        if prev is None:
            if len(self.scenario_ids) < 32:
                self.scenario_ids.append(sid)
        elif msg.tick > prev + 1:
            self.tick_gaps += 1
            self.ticks_missing += msg.tick - prev - 1
        elif msg.tick <= prev:
            self.ticks_out_of_order += 1
        if prev is None or msg.tick > prev:
            self.last_tick[sid] = msg.tick

    @property
    def rate_hz(self) -> float | None:
        """Mean arrival rate of valid manifests (needs two of them)."""
        if self.manifests < 2 or self.first_s is None or self.last_s is None:
            return None
        span = self.last_s - self.first_s
        return (self.manifests - 1) / span if span > 0 else None


class _Spinner:
    """The listener's wait: asleep until data comes, or, with a spin, asleep until just before
    the next manifest is due and then polling without sleeping (``--spin-us``)."""

    def __init__(self, rx: ManifestReceiver, spin_s: float) -> None:
        self.rx = rx
        self.spin_s = spin_s
        self.clock = ArrivalClock() if spin_s > 0 else None
        self.caught = 0
        """Manifests whose first datagram came while polling."""
        self._first_seen: float | None = None  # first datagram since the last delivery
        self._spun = False

    def wait(self, now: float, cap_s: float) -> bool:
        """Wait at most ``cap_s`` for a datagram; True if one is ready."""
        due = self.clock.next_due() if self.clock is not None else None
        spun = False
        if due is None or now >= due + self.spin_s:
            ready = self.rx.wait(cap_s)
        else:
            begin = due - self.spin_s / 4  # arrivals jitter a little either side of the estimate
            ready = begin > now and self.rx.wait(min(cap_s, begin - now))
            if not ready and time.monotonic() >= begin:
                ready = spun = self.rx.spin(min(due + self.spin_s, now + cap_s))
        if ready and self._first_seen is None:
            self._first_seen, self._spun = time.monotonic(), spun
        return ready

    def delivered(self) -> None:
        """A manifest was delivered: learn when its first datagram came."""
        if self._first_seen is None:
            return
        if self.clock is not None:
            self.clock.observe(self._first_seen)
            self.caught += self._spun
        self._first_seen = None


def _verdict(summary: StreamSummary, dropped: dict[str, int]) -> tuple[str, int]:
    invalid = sum(dropped.values())
    if invalid:
        reasons = ", ".join(f"{k}={v}" for k, v in dropped.items() if v)
        return f"FAIL: {invalid} invalid datagram(s) ({reasons})", 1
    if summary.manifests == 0:
        return "NO DATA: no manifest received", 1
    return f"PASS: {summary.manifests} valid manifest(s), no invalid datagrams", 0


def listen(
    port: Annotated[int, typer.Option("--port", "-p", help="UDP port to bind (0 = any).")] = (
        MANIFEST_PORT
    ),
    host: Annotated[
        str, typer.Option("--host", help="Address to bind (loopback unless you say otherwise).")
    ] = DEFAULT_HOST,
    count: Annotated[
        int | None,
        typer.Option(
            "--count", "-n", min=1, help="Stop after N valid manifests (default: no limit)."
        ),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option("--duration", "-d", min=0.0, help="Stop after S seconds (default: no limit)."),
    ] = None,
    json_lines: Annotated[
        bool,
        typer.Option("--json", help="Print each valid manifest as one JSON line on stdout."),
    ] = False,
    summary_json: Annotated[
        bool,
        typer.Option("--summary-json", help="Print only the summary, as one JSON line on stdout."),
    ] = False,
    codec: Annotated[
        str,
        typer.Option(help="Validator: fast (msgspec structs, same verdicts) or pydantic."),
    ] = "fast",
    log_arrivals: Annotated[
        Path | None,
        typer.Option(
            help="Write 'tick scenario_id t_monotonic_s' per valid manifest to this file "
            "(latency studies; default: none: not written)."
        ),
    ] = None,
    spin_us: Annotated[
        float,
        typer.Option(
            "--spin-us",
            min=0.0,
            max=100_000.0,
            help="Poll without sleeping from just before the next manifest is due (learnt from "
            "the stream's arrivals) for up to this many µs: lower latency where idle CPUs wake "
            "slowly, for that much CPU a manifest. 0: always sleep until data comes.",
        ),
    ] = 0.0,
) -> None:
    """Validate the ScenarioManifest stream on UDP and print a summary and a verdict.

    Manifests sent in numbered parts are reassembled first. Stops after --count valid
    manifests, after --duration seconds, or on Ctrl-C (SIGINT) or SIGTERM. Exit status: 0 when
    every datagram was a valid manifest or part of one, 1 when any was refused (or a manifest
    stayed incomplete) or nothing arrived. With --json, the summary goes to stderr as one JSON
    line. --log-arrivals stamps each manifest once it is reassembled and validated, on the
    system's monotonic clock (the one ``time.monotonic()`` reads in every process).
    """
    if codec not in ("fast", "pydantic"):
        raise ConfigError(f"--codec {codec!r} must be fast or pydantic")
    if log_arrivals is not None:
        prepare_output(log_arrivals, flag="--log-arrivals")
    rx = ManifestReceiver(host, port, fast=codec == "fast")
    arrivals = None if log_arrivals is None else open(log_arrivals, "w")
    bound_host, bound_port = rx.address
    print(f"listening on {bound_host}:{bound_port} (UDP)", file=sys.stderr, flush=True)

    stop = {"flag": False}

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    summary = StreamSummary()
    start = time.monotonic()
    next_status = start + 1.0
    out = sys.stdout
    # What is alive now lives as long as the listener: a full collection walking it stalls a
    # 1000-entity stream for tens of milliseconds (parts then go overdue), so freeze it.
    gc.freeze()
    # Young garbage is collected once a manifest is handled (or when nothing came), not in the
    # middle of decoding the next one.
    collector = SlackCollector()
    collector.start()
    spinner = _Spinner(rx, spin_us / 1e6)
    try:
        while not stop["flag"]:
            now = time.monotonic()
            remaining = None if duration is None else start + duration - now
            if remaining is not None and remaining <= 0:
                break
            ready = spinner.wait(now, 0.1 if remaining is None else min(0.1, remaining))
            delivered = rx.poll_timed()
            if delivered:
                spinner.delivered()
            for msg, validated in delivered:
                summary.add(msg, validated)
                if arrivals is not None:
                    arrivals.write(f"{msg.tick} {msg.scenario_id} {validated:.6f}\n")
                if json_lines:
                    out.write(_wire_text(msg))
                    out.write("\n")
                if count is not None and summary.manifests >= count:
                    stop["flag"] = True
                    break
            if delivered or not ready:
                delivered.clear()  # the manifests are freed now, in the wait for the next one
                msg = None
                collector.idle()
            arrived = time.monotonic()
            if json_lines:
                out.flush()
            elif arrived >= next_status and not summary_json:
                next_status = arrived + 1.0
                rate = summary.rate_hz
                ents = "-" if summary.entities_last is None else summary.entities_last
                print(
                    f"t={arrived - start:6.1f}s manifests={summary.manifests} "
                    f"rate={'-' if rate is None else f'{rate:.1f} Hz'} "
                    f"entities={ents} invalid={rx.stats.dropped_total}",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        collector.stop()
        gc.unfreeze()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        elapsed = time.monotonic() - start
        stats = rx.stats.as_dict()
        rx.close()
        if arrivals is not None:
            arrivals.close()

    dropped: dict[str, int] = stats["dropped"]  # type: ignore[assignment]
    verdict, code = _verdict(summary, dropped)
    report: dict[str, Any] = {
        "listened_s": round(elapsed, 3),
        "address": f"{bound_host}:{bound_port}",
        "datagrams": stats["datagrams"],
        "parts": stats["parts"],
        "pending_manifests": stats["pending"],
        "joined_mid_manifest": stats["joined_mid_manifest"],
        "codec": codec,
        "valid_manifests": summary.manifests,
        "rate_hz": None if summary.rate_hz is None else round(summary.rate_hz, 3),
        "entities": {
            "last": summary.entities_last,
            "min": summary.entities_min,
            "max": summary.entities_max,
        },
        "scenario_ids": summary.scenario_ids,
        "tick_gaps": summary.tick_gaps,
        "ticks_missing": summary.ticks_missing,
        "ticks_out_of_order": summary.ticks_out_of_order,
        "invalid": dropped,
        "invalid_total": sum(dropped.values()),
        "spin_us": spin_us,
        "caught_spinning": spinner.caught,
        "verdict": verdict,
    }
    if summary_json:
        print(json.dumps({"summary": report}), flush=True)
    elif json_lines:
        print(json.dumps({"summary": report}), file=sys.stderr, flush=True)
    else:
        _print_summary(report, rx.stats.last_error)
    raise typer.Exit(code)


def _wire_text(msg: Any) -> str:
    if isinstance(msg, ScenarioManifest):
        return msg.to_json()
    return icd_fast.encode(msg).decode("utf-8")


def _print_summary(report: dict[str, Any], last_error: dict[str, str]) -> None:
    rate = report["rate_hz"]
    ents = report["entities"]
    lines = [
        f"address:          {report['address']}",
        f"listened:         {report['listened_s']:.2f} s",
        f"datagrams:        {report['datagrams']} ({report['parts']} parts of fragmented "
        f"manifests, {report['pending_manifests']} manifests still pending)",
        f"valid manifests:  {report['valid_manifests']}",
        f"rate:             {'-' if rate is None else f'{rate:.2f} Hz'}",
        f"entities:         last {ents['last']}, min {ents['min']}, max {ents['max']}",
        f"scenario ids:     {', '.join(report['scenario_ids']) or '-'}",
        f"tick gaps:        {report['tick_gaps']} ({report['ticks_missing']} ticks missing, "
        f"{report['ticks_out_of_order']} out of order)",
        f"invalid total:    {report['invalid_total']}",
    ]
    if report["spin_us"]:
        lines.append(
            f"spin:             {report['spin_us']:g} µs; {report['caught_spinning']} manifests "
            "arrived while polling"
        )
    for reason in DropReason:
        n = report["invalid"].get(reason.value, 0)
        line = f"  {reason.value + ':':16s}{n}"
        if n and reason.value in last_error:
            line += f"  (last: {last_error[reason.value][:120]})"
        lines.append(line)
    lines.append(f"verdict:          {report['verdict']}")
    print("\n".join(lines), flush=True)
