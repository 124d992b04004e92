"""A twin session: validate manifests, count the refused ones, write frames and a report."""

from __future__ import annotations

import json
import logging
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from PIL import Image

from mjtestbed.errors import ConfigError, IcdError
from mjtestbed.icd import IcdParseError, ScenarioManifest, parse_manifest
from mjtestbed.sensing import SensorParams
from mjtestbed.twin.rendering import TwinRenderer
from mjtestbed.twin.terrain import TwinTerrain

log = logging.getLogger(__name__)

__all__ = ["InvalidManifest", "TwinReport", "TwinSession", "first_valid", "render_texts"]


@dataclass(frozen=True)
class InvalidManifest:
    """One manifest refused by the ICD validation.

    Attributes:
        index: position in the source (0-based line, datagram or record number; -1 if unknown).
        reason: the :class:`~mjtestbed.icd.DropReason` value (``schema_invalid``, ``nan``, ...).
        message: the validation message naming the field.
    """

    index: int
    reason: str
    message: str


@dataclass
class TwinReport:
    """What a twin run consumed and wrote.

    Attributes:
        source: what was read (path, ``udp://host:port``, ``config:...``).
        received: manifests (or datagrams) consumed, valid or not.
        valid: manifests that passed validation.
        invalid: the refused ones (the first 100 kept; ``invalid_counts`` counts all).
        invalid_counts: refused manifests per reason.
        frames: the PNG frames written, in order.
        frame_ticks: the tick of each frame.
        gif: the animated GIF, if written.
        render_s: wall time spent drawing and writing frames.
    """

    source: str
    received: int = 0
    valid: int = 0
    invalid: list[InvalidManifest] = field(default_factory=list)
    invalid_counts: Counter[str] = field(default_factory=Counter)
    frames: list[Path] = field(default_factory=list)
    frame_ticks: list[int] = field(default_factory=list)
    gif: Path | None = None
    render_s: float = 0.0

    @property
    def invalid_total(self) -> int:
        """All refused manifests."""
        return sum(self.invalid_counts.values())

    def add_invalid(self, index: int, reason: str, message: str, count: int = 1) -> None:
        """Record ``count`` refused manifests of one reason."""
        self.invalid_counts[reason] += count
        if len(self.invalid) < 100:
            self.invalid.append(InvalidManifest(index, reason, message))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``twin_report.json``)."""
        return {
            "source": self.source,
            "received": self.received,
            "valid": self.valid,
            "invalid": self.invalid_total,
            "invalid_by_reason": dict(sorted(self.invalid_counts.items())),
            "invalid_examples": [
                {"index": i.index, "reason": i.reason, "message": i.message}
                for i in self.invalid[:20]
            ],
            "frames": len(self.frames),
            "first_frame": str(self.frames[0]) if self.frames else None,
            "frame_ticks": self.frame_ticks,
            "gif": str(self.gif) if self.gif else None,
            "render_s": round(self.render_s, 3),
        }


class TwinSession:
    """Validates a stream of manifests and writes every ``every``-th valid one as a frame.

    Args:
        renderer: the renderer (holds terrain and trajectories).
        out_dir: where ``frame_00000.png``... go (created).
        every: draw one frame every ``every`` valid manifests, and the last one (all are
            validated and extend the trajectories).
        gif: also write ``twin.gif`` (Pillow) from the frames at :meth:`finish`.
        source: label for the report.
        gif_fps: GIF frame rate.
    """

    def __init__(
        self,
        renderer: TwinRenderer,
        out_dir: str | Path,
        *,
        every: int = 1,
        gif: bool = False,
        source: str = "",
        gif_fps: float = 10.0,
    ) -> None:
        if every < 1:
            raise ConfigError(f"every={every} is below 1")
        self.renderer = renderer
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.every = int(every)
        self.gif = gif
        self.gif_fps = gif_fps
        self.report = TwinReport(source=source)
        self._pending: ScenarioManifest | None = None

    def feed_text(self, data: str | bytes, index: int = -1) -> ScenarioManifest | None:
        """Validate one manifest's JSON and, if valid, feed it; returns it or None."""
        self.report.received += 1
        try:
            manifest = parse_manifest(data)
        except IcdParseError as exc:
            self.report.add_invalid(index, exc.reason.value, str(exc))
            log.info("invalid manifest #%d (%s): %s", index, exc.reason.value, exc)
            return None
        self._accept(manifest)
        return manifest

    def feed_manifest(self, manifest: ScenarioManifest) -> None:
        """Feed a manifest already validated (e.g. by a receiver)."""
        self.report.received += 1
        self._accept(manifest)

    def _accept(self, manifest: ScenarioManifest) -> None:
        self.report.valid += 1
        if (self.report.valid - 1) % self.every:
            self.renderer.observe(manifest)
            self._pending = manifest
            return
        self._pending = None
        self._draw(manifest)

    def _draw(self, manifest: ScenarioManifest) -> None:
        t0 = time.perf_counter()
        img = self.renderer.render(manifest)
        path = self.out_dir / f"frame_{len(self.report.frames):05d}.png"
        img.save(path, compress_level=1)
        self.report.frames.append(path)
        self.report.frame_ticks.append(manifest.tick)
        self.report.render_s += time.perf_counter() - t0

    def finish(self) -> TwinReport:
        """Draw the last valid manifest if ``every`` skipped it (the episode's end state), write
        the GIF (if asked) and ``twin_report.json``; return the report."""
        if self._pending is not None:
            self._draw(self._pending)
            self._pending = None
        if self.gif and self.report.frames:
            first, *rest = (Image.open(p) for p in self.report.frames)
            path = self.out_dir / "twin.gif"
            first.save(
                path,
                save_all=True,
                append_images=rest,
                duration=max(20, round(1000.0 / self.gif_fps)),
                loop=0,
            )
            for im in (first, *rest):
                im.close()
            self.report.gif = path
        (self.out_dir / "twin_report.json").write_text(
            json.dumps(self.report.as_dict(), indent=2), encoding="utf-8"
        )
        return self.report

    def consume(self, texts: Iterable[str | bytes]) -> TwinReport:
        """Feed every text of ``texts`` (index = position) and :meth:`finish`."""
        for i, text in enumerate(texts):
            self.feed_text(text, i)
        return self.finish()


def render_texts(
    texts: Iterable[str | bytes],
    out_dir: str | Path,
    terrain: TwinTerrain | None,
    *,
    every: int = 1,
    gif: bool = False,
    sensor: SensorParams | None = None,
    max_px: int = 768,
    sut_id: str = "vehicle-0",
    source: str = "",
) -> TwinReport:
    """Validate and render manifest JSON texts (from a file or a recording)."""
    renderer = TwinRenderer(terrain, sensor=sensor, sut_id=sut_id, max_px=max_px)
    session = TwinSession(renderer, out_dir, every=every, gif=gif, source=source)
    return session.consume(texts)


def first_valid(texts: Iterable[str | bytes]) -> ScenarioManifest | None:
    """The first text that validates as a manifest, or None."""
    for t in texts:
        try:
            return parse_manifest(t)
        except IcdError:
            continue
    return None
