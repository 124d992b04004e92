"""Where a twin's manifests come from: a recording, a JSONL file, a UDP stream, a kernel run."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.icd import ScenarioManifest
from mjtestbed.sensing import SensorParams
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.twin.rendering import TwinRenderer
from mjtestbed.twin.session import TwinReport, TwinSession, first_valid
from mjtestbed.twin.terrain import TwinTerrain

log = logging.getLogger(__name__)

__all__ = [
    "episode_documents",
    "manifests_from_jsonl",
    "manifests_from_rrd",
    "run_config",
    "run_udp",
    "terrain_from_rrd",
    "write_rrd_manifests",
]


def manifests_from_jsonl(path: str | Path) -> Iterator[str]:
    """The lines of a JSONL file (one manifest a line; blank lines are skipped).

    Raises:
        ConfigError: no such file.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"manifest file {p} does not exist")
    with p.open("r", encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.strip():
                yield line.rstrip("\n")


def manifests_from_rrd(path: str | Path) -> list[str]:
    """The manifest JSON texts logged at ``world/manifest`` of a recording, in tick order.

    Raises:
        ConfigError: no such file, or not a readable recording.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"recording {p} does not exist")
    from mjtestbed.recording.recorder import read_manifests

    try:
        return read_manifests(p)
    except (OSError, ValueError, RuntimeError) as exc:
        raise ConfigError(f"recording {p} cannot be read: {exc}") from exc


def _rrd_static(path: Path) -> dict[str, Any]:
    """Static documents and images of a recording: config, seed, elevation, classes."""
    from rerun.chunk import RrdReader

    want = {"/episode/config", "/episode/seed", "/map/elevation", "/map/classes"}
    out: dict[str, Any] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        ep = str(chunk.entity_path)
        if ep not in want:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        text = next((n for n in names if n.endswith("TextDocument:text")), None)
        if text is not None:
            vals = [v for row in batch.column(text).to_pylist() for v in (row or ())]
            if vals:
                out[ep] = vals[-1]
            continue
        buf = next((n for n in names if n.endswith(":buffer")), None)
        fmt = next((n for n in names if n.endswith(":format")), None)
        if buf is None or fmt is None:
            continue
        f = batch.column(fmt).to_pylist()[-1][-1]
        col = batch.column(buf)
        while str(col.type).startswith(("list", "large_list")):
            col = col.flatten()  # one row of one image: the bytes of the last image remain
        raw = np.asarray(col.to_numpy(zero_copy_only=False), np.uint8)
        raw = raw[raw.size - f["width"] * f["height"] * (4 if ep == "/map/elevation" else 1) :]
        raw = raw.tobytes()
        dtype = np.float32 if ep == "/map/elevation" else np.uint8
        arr = np.frombuffer(raw, dtype)
        if arr.size == f["width"] * f["height"]:
            out[ep] = arr.reshape(f["height"], f["width"])
    return out


def episode_documents(path: str | Path) -> dict[str, str]:
    """The JSON texts of a recording's ``/episode/config`` and ``/episode/seed`` (those logged)."""
    st = _rrd_static(Path(path))
    return {k: v for k, v in st.items() if k in ("/episode/config", "/episode/seed")}


def terrain_from_rrd(path: str | Path, manifest: ScenarioManifest | None = None) -> TwinTerrain:
    """The terrain of a recorded episode.

    The episode's config and seed (``episode/config``, ``episode/seed``) rebuild the exact
    heightmap the kernel used; if that fails (e.g. a terrain file that is not here), the
    logged ``map/elevation`` image is placed on the manifest's ``world_bounds``. Classes come
    from ``map/classes`` when logged.

    Raises:
        ConfigError: the recording holds neither a usable config nor an elevation image.
    """
    p = Path(path)
    st = _rrd_static(p)
    classes = st.get("/map/classes")
    if classes is not None:
        classes = (classes.astype(np.int16) - 1).clip(0, 255).astype(np.uint8)
    hm: Heightmap | None = None
    cfg_text, seed_text = st.get("/episode/config"), st.get("/episode/seed")
    if cfg_text and seed_text:
        try:
            from mjtestbed.kernel.config import parse_config
            from mjtestbed.kernel.scenario import SeedStreams, load_terrain

            cfg = parse_config(json.loads(cfg_text), source=f"{p}:episode/config")
            seed = int(json.loads(seed_text)["seed"])
            hm, _ = load_terrain(cfg, SeedStreams.from_seed(seed))
            if classes is None or classes.shape != hm.shape:
                return TwinTerrain.from_heightmap(
                    hm, cfg.terrain.slope_max_deg, cfg.terrain.key_percentile
                )
        except Exception as exc:  # any failure to rebuild: fall back to the logged image
            log.warning(
                "cannot rebuild the terrain from %s's config (%s); using map/elevation", p, exc
            )
            hm = None
    if hm is None:
        elev = st.get("/map/elevation")
        if elev is not None and manifest is None:
            manifest = first_valid(manifests_from_rrd(p))
        if elev is None or manifest is None:
            raise ConfigError(
                f"recording {p} has no usable episode/config nor map/elevation with a manifest; "
                "pass --preset/--seed or --heightmap"
            )
        b = manifest.world_bounds
        rows, cols = elev.shape
        hm = Heightmap.from_array(
            elev,
            ((b.x_max_m - b.x_min_m) / (cols - 1), (b.y_max_m - b.y_min_m) / (rows - 1)),
            origin_m=(b.x_min_m, b.y_min_m),
        )
        if classes is None or classes.shape != hm.shape:
            return TwinTerrain.from_heightmap(hm)
    return TwinTerrain(hm, classes)


def write_rrd_manifests(path: str | Path, texts: Iterable[tuple[int, str]]) -> Path:
    """Write ``(tick, manifest JSON)`` pairs to a ``.rrd`` with the recorder's layout.

    ``world/manifest`` as ``TextDocument(media_type="application/json")`` on timeline
    ``tick``, as :mod:`mjtestbed.recording.recorder` logs it (for tests and for converting JSONL
    logs).
    """
    import rerun as rr

    from mjtestbed.recording.recorder import MANIFEST_PATH, TIMELINE

    p = Path(path)
    rec = rr.RecordingStream("mjtestbed", recording_id=f"twin-{p.stem}", send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(p))
    for tick, text in texts:
        rec.set_time(TIMELINE, sequence=int(tick))
        rec.log(MANIFEST_PATH, rr.TextDocument(text, media_type="application/json"))
    rec.flush()
    rec.disconnect()
    return p


def run_udp(
    session_factory: Callable[[], TwinSession] | TwinSession,
    *,
    host: str = "127.0.0.1",
    port: int = 3000,
    duration_s: float | None = None,
    idle_timeout_s: float = 2.0,
    max_manifests: int | None = None,
    on_ready: Callable[[tuple[str, int]], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> TwinReport:
    """Render a live manifest stream from UDP until it goes quiet.

    Uses the ICD's :class:`~mjtestbed.transport.udp.ManifestReceiver`: every datagram is
    validated; refused ones are counted per reason in the report (with the last message of
    each reason). Ends after ``duration_s``, after ``max_manifests`` valid manifests, when
    ``stop()`` returns True, or ``idle_timeout_s`` after the last datagram (once one came).

    Args:
        session_factory: the session (or a callable making it).
        host: address to bind (loopback by default).
        port: UDP port; 0 picks a free one (see ``on_ready``).
        duration_s: stop after this long in seconds (None: no limit).
        idle_timeout_s: stop this long after the last datagram.
        max_manifests: stop after this many valid manifests.
        on_ready: called with the bound ``(host, port)`` before waiting.
        stop: polled between datagrams; True ends the run.

    Raises:
        IcdError: the port cannot be bound.
    """
    from mjtestbed.transport.udp import ManifestReceiver

    session = session_factory if isinstance(session_factory, TwinSession) else session_factory()
    with ManifestReceiver(host, port) as rx:
        addr = rx.address
        session.report.source = session.report.source or f"udp://{addr[0]}:{addr[1]}"
        if on_ready is not None:
            on_ready(addr)
        t_start = time.monotonic()
        last = None
        while True:
            now = time.monotonic()
            if duration_s is not None and now - t_start >= duration_s:
                break
            if last is not None and now - last >= idle_timeout_s:
                break
            if stop is not None and stop():
                break
            if max_manifests is not None and session.report.valid >= max_manifests:
                break
            if not rx.wait(0.05):
                continue
            before = rx.stats.datagrams
            for m in rx.poll():
                session.feed_manifest(m)
                if max_manifests is not None and session.report.valid >= max_manifests:
                    break
            if rx.stats.datagrams > before:
                last = time.monotonic()
        stats = rx.stats
    # every datagram was counted by the receiver; the refused ones go in the report by reason
    for reason, count in stats.dropped.items():
        session.report.add_invalid(-1, reason, stats.last_error.get(reason, ""), count)
        session.report.received += count
    return session.finish()


def run_config(
    config: str | Path | None,
    out_dir: str | Path,
    *,
    seed: int = 0,
    backend: str | None = "kinematic",
    max_ticks: int | None = None,
    every: int = 1,
    gif: bool = False,
    sensor: SensorParams | None = None,
    max_px: int = 768,
    sut_id: str = "vehicle-0",
    overrides: dict[str, Any] | None = None,
) -> TwinReport:
    """Run one episode with the kernel and render it (the twin with the exact logic modules).

    Each tick's manifest is serialised to JSON and validated back, exactly as a listener
    would receive it, before it is drawn.

    Args:
        config: episode TOML (None: the shipped default).
        out_dir: frame folder.
        seed: episode seed.
        backend: physics backend (``"kinematic"``, the fast 2-D one, by default; None keeps
            the config's).
        max_ticks: cap on the episode length in ticks.
        every: frame every N ticks.
        gif: also write an animated GIF.
        sensor: the SUT's sensor.
        max_px: frame map size.
        sut_id: the SUT's entity id.
        overrides: dotted-key config updates (``{"entities": 4}``).
    """
    from mjtestbed.kernel.config import as_config
    from mjtestbed.kernel.kernel import EnvironmentLogicKernel

    cfg = as_config(config)
    updates: dict[str, Any] = dict(overrides or {})
    if backend is not None:
        updates["backend"] = backend
    if max_ticks is not None:
        updates["mission.max_ticks"] = int(max_ticks)
    if updates:
        cfg = cfg.override(updates)
    kernel = EnvironmentLogicKernel(cfg, seed)
    try:
        manifest = kernel.reset()
        sc = kernel.scenario
        terrain = TwinTerrain(sc.heightmap, sc.analysis.classes)
        renderer = TwinRenderer(terrain, sensor=sensor, sut_id=sut_id, max_px=max_px)
        session = TwinSession(
            renderer, out_dir, every=every, gif=gif, source=f"config:{config or 'default'}"
        )
        session.feed_text(manifest.to_json(), 0)
        while not kernel.done:
            rec = kernel.step()
            session.feed_text(rec.manifest.to_json(), rec.tick)
    finally:
        kernel.close()
    return session.finish()
