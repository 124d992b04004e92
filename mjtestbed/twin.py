"""Headless 2-D digital twin (paper section 6.1): PNG frames of an episode and what the SUT sees.

Each frame shows the terrain class map over a hillshade, the SUT's viewshed (terrain it cannot
see is shaded), every entity with its heading, status colour and fuel bar, the trajectories so
far, which entities the SUT sees (filled, with a sight line) and which it does not (hollow),
and a header with the tick, the threat level, visibility and the effective sensor range.

Manifests come from a rerun ``.rrd`` recording (``world/manifest``, see
:mod:`mjtestbed.recording`), a JSONL file (one manifest a line), a live UDP stream (the ICD's
port 3000) or a kernel run. Every manifest is validated against the ICD
(:func:`mjtestbed.icd.parse_manifest`) before anything is drawn; invalid ones are counted with
their reasons in the :class:`TwinReport` and never drawn.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mjtestbed.enums import OperationalStatus, TerrainClass, ThreatLevel
from mjtestbed.errors import ConfigError, IcdError
from mjtestbed.icd import EntityKind, IcdParseError, ScenarioManifest, parse_manifest
from mjtestbed.sensing import SensorParams, effective_range_m, viewshed, visible_entities
from mjtestbed.terrain.heightmap import Heightmap

log = logging.getLogger(__name__)

__all__ = [
    "CLASS_COLORS",
    "STATUS_COLORS",
    "THREAT_COLORS",
    "InvalidManifest",
    "TwinRenderer",
    "TwinReport",
    "TwinSession",
    "TwinTerrain",
    "hillshade",
    "manifests_from_jsonl",
    "manifests_from_rrd",
    "run_config",
    "run_udp",
    "terrain_from_rrd",
    "write_rrd_manifests",
]

CLASS_COLORS: dict[int, tuple[int, int, int]] = {
    int(TerrainClass.NO_GO): (190, 60, 50),
    int(TerrainClass.KEY_TERRAIN): (225, 190, 60),
    int(TerrainClass.MOBILITY_CORRIDOR): (95, 160, 85),
}
STATUS_COLORS: dict[str, tuple[int, int, int]] = {
    OperationalStatus.NOMINAL.value: (40, 210, 90),
    OperationalStatus.CRITICAL.value: (255, 140, 0),
    OperationalStatus.RESUPPLYING.value: (60, 150, 255),
    OperationalStatus.DISABLED.value: (110, 110, 110),
}
THREAT_COLORS: dict[str, tuple[int, int, int]] = {
    ThreatLevel.LOW.value: (60, 180, 75),
    ThreatLevel.ELEVATED.value: (240, 170, 30),
    ThreatLevel.HIGH.value: (220, 40, 40),
}
_VEHICLES = (EntityKind.TRACKED_VEHICLE, EntityKind.WHEELED_VEHICLE)
_MARKERS = (EntityKind.GOAL, EntityKind.WAYPOINT)
_HEADER_PX = 46
_FOOTER_PX = 22
_SEEN = (255, 235, 60)
_TRAIL_SUT = (255, 120, 40)
_TRAIL_OTHER = (150, 200, 255)


# ------------------------------------------------------------------------------------------
# terrain background
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TwinTerrain:
    """The map a twin draws on.

    Attributes:
        heightmap: the terrain (LOS and viewsheds are computed on it).
        classes: ``(rows, cols)`` uint8 TerrainClass codes, row 0 north, or None (drawn grey).
    """

    heightmap: Heightmap
    classes: np.ndarray | None = None

    @classmethod
    def from_heightmap(
        cls, hm: Heightmap, slope_max_deg: float = 30.0, key_percentile: float = 80.0
    ) -> TwinTerrain:
        """Classify ``hm`` with the terrain analysis and wrap it."""
        from mjtestbed.terrain.analysis import analyze

        return cls(hm, analyze(hm, slope_max_deg, key_percentile).classes)

    @classmethod
    def from_preset(cls, name: str, seed: int = 0, size: int | None = None) -> TwinTerrain:
        """A shipped terrain preset (``terrain/*.toml``), classified with the defaults."""
        from mjtestbed.terrain.presets import generate_preset

        return cls.from_heightmap(generate_preset(name, seed=seed, size=size))

    @classmethod
    def from_file(cls, path: str | Path) -> TwinTerrain:
        """A heightmap file (PNG + JSON sidecar, .npy, GeoTIFF), classified with the defaults."""
        from mjtestbed.terrain.io import read_heightmap

        return cls.from_heightmap(read_heightmap(path))


def hillshade(hm: Heightmap, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian hillshade in [0, 1], ``(rows, cols)`` float32, row 0 north.

    The light comes from ``azimuth_deg`` (clockwise from north) at ``altitude_deg`` above the
    horizon, the usual cartographic convention (GDAL ``gdaldem hillshade``).
    """
    z = hm.elevation_m.astype(np.float32)
    dx, dy = hm.cell_size_m
    dz_drow, dz_dcol = np.gradient(z, dy, dx)
    dzdx, dzdy = dz_dcol, -dz_drow  # east, north
    az, alt = math.radians(azimuth_deg), math.radians(altitude_deg)
    lx, ly, lz = math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)
    shade = (lz - lx * dzdx - ly * dzdy) / np.sqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    return np.clip(shade, 0.0, 1.0).astype(np.float32)


def _background(terrain: TwinTerrain) -> np.ndarray:
    """``(rows, cols, 3)`` uint8: class colours modulated by the hillshade."""
    hm = terrain.heightmap
    shade = hillshade(hm)
    if terrain.classes is not None:
        lut = np.full((256, 3), 128, np.uint8)
        for code, rgb in CLASS_COLORS.items():
            lut[code] = rgb
        base = lut[terrain.classes].astype(np.float32)
    else:
        base = np.full((*hm.shape, 3), 150.0, np.float32)
    rgb = base * (0.45 + 0.55 * shade)[..., None]
    rgb[hm.nodata] = (30, 30, 30)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType
        return ImageFont.load_default()


# ------------------------------------------------------------------------------------------
# renderer
# ------------------------------------------------------------------------------------------
def _yaw_rad(e: Any) -> float:
    """Heading as the ENU yaw (counter-clockwise from east)."""
    if e.heading_deg is not None:
        return math.radians(90.0 - e.heading_deg)
    w, x, y, z = e.quat_wxyz
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _resample_rgb(rgb: np.ndarray, width: int, height: int) -> Image.Image:
    """Scale ``(rows, cols, 3)`` uint8 posts to ``width x height`` pixels, up or down.

    Post ``(r, c)`` lands on pixel ``(c (width - 1) / (cols - 1), r (height - 1) / (rows - 1))``,
    the mapping of :meth:`TwinRenderer.to_px`. PIL's source box for that mapping starts half a
    scale step before the first post, which is outside the image when downsampling (more posts
    than pixels), and PIL refuses a box outside its image: the posts are padded with their edge
    values so the box always lies inside.
    """
    rows, cols = rgb.shape[:2]
    sx, sy = (cols - 1) / max(width - 1, 1), (rows - 1) / max(height - 1, 1)
    # the filter's support reaches up to one scale step past the box: pad by that, plus one
    px, py = math.ceil(sx) + 1, math.ceil(sy) + 1
    padded = np.pad(rgb, ((py, py), (px, px), (0, 0)), mode="edge")
    bx, by = px + 0.5 - 0.5 * sx, py + 0.5 - 0.5 * sy
    box = (bx, by, bx + sx * width, by + sy * height)
    return Image.fromarray(padded).resize((width, height), Image.Resampling.BILINEAR, box=box)


class TwinRenderer:
    """Draws frames of manifests over one terrain; keeps the trajectories between frames.

    The static background (class map and hillshade, scaled to the frame) is rendered once.
    Call :meth:`observe` for every manifest in order (it extends the trajectories) and
    :meth:`render` for those that become frames (it observes too).

    Args:
        terrain: the map, or None to draw on a plain background sized by the first manifest's
            ``world_bounds`` (then there is no LOS or viewshed).
        sensor: the SUT's sensor (heights, range); visibility comes from each manifest.
        sut_id: entity id of the system under test's vehicle; when absent from a manifest, the
            first vehicle is used.
        max_px: the map's longer side in pixels (the header and footer are added).
        show_viewshed: shade the terrain the SUT cannot see.
    """

    def __init__(
        self,
        terrain: TwinTerrain | None,
        *,
        sensor: SensorParams | None = None,
        sut_id: str = "vehicle-0",
        max_px: int = 768,
        show_viewshed: bool = True,
    ) -> None:
        if max_px < 64:
            raise ConfigError(f"max_px={max_px} is below 64")
        self.terrain = terrain
        self.sensor = sensor or SensorParams()
        self.sut_id = sut_id
        self.max_px = int(max_px)
        self.show_viewshed = show_viewshed and terrain is not None
        self.trails: dict[str, list[tuple[float, float]]] = {}
        self._bg: Image.Image | None = None
        self._extent: tuple[float, float, float, float] | None = None
        self._font = _font(14)
        self._small = _font(11)
        if terrain is not None:
            self._setup(terrain.heightmap.extent_m, _background(terrain))

    # geometry -----------------------------------------------------------------------------
    def _setup(self, extent: tuple[float, float, float, float], rgb: np.ndarray | None) -> None:
        x0, y0, x1, y1 = extent
        w_m, h_m = max(x1 - x0, 1e-6), max(y1 - y0, 1e-6)
        scale = self.max_px / max(w_m, h_m)
        self.map_w = max(64, round(w_m * scale))
        self.map_h = max(64, round(h_m * scale))
        self._extent = extent
        if rgb is None:
            bg = Image.new("RGB", (self.map_w, self.map_h), (120, 120, 120))
        else:
            # the source box that puts post (r, c) at to_px's pixel: u = x_px (n - 1) / (w - 1)
            bg = _resample_rgb(rgb, self.map_w, self.map_h)
        self._bg = bg
        arr = np.asarray(bg).astype(np.float32)
        # terrain the SUT cannot see: dark grey (its hillshade kept); visible: the colour map
        lum = arr.mean(axis=2, keepdims=True)
        self._bg_hidden = np.repeat(lum * 0.4 + 15, 3, axis=2).astype(np.uint8)
        self._bg_visible = np.asarray(bg)
        if self.terrain is not None:
            rows, cols = self.terrain.heightmap.shape
            # nearest post of every pixel, with the same mapping as to_px (for the overlay)
            self._pr = np.rint(np.arange(self.map_h) / (self.map_h - 1) * (rows - 1)).astype(
                np.intp
            )
            self._pc = np.rint(np.arange(self.map_w) / (self.map_w - 1) * (cols - 1)).astype(
                np.intp
            )

    @property
    def frame_size(self) -> tuple[int, int] | None:
        """``(width, height)`` of a frame in pixels, once known."""
        if self._bg is None:
            return None
        return self.map_w, self.map_h + _HEADER_PX + _FOOTER_PX

    def to_px(self, x: float, y: float) -> tuple[float, float]:
        """World ENU metres to frame pixels (y down, below the header)."""
        if self._extent is None:
            raise ConfigError("the renderer has no extent yet: observe a manifest first")
        x0, y0, x1, y1 = self._extent
        px = (x - x0) / max(x1 - x0, 1e-9) * (self.map_w - 1)
        py = _HEADER_PX + (y1 - y) / max(y1 - y0, 1e-9) * (self.map_h - 1)
        return px, py

    # state --------------------------------------------------------------------------------
    def observe(self, manifest: ScenarioManifest) -> None:
        """Extend the trajectories with one manifest (in tick order)."""
        if self._bg is None:
            b = manifest.world_bounds
            self._setup((b.x_min_m, b.y_min_m, b.x_max_m, b.y_max_m), None)
        for e in manifest.entities:
            if e.kind not in _VEHICLES:
                continue
            trail = self.trails.setdefault(e.id, [])
            p = (float(e.position_m[0]), float(e.position_m[1]))
            if not trail or trail[-1] != p:
                trail.append(p)

    def _sut(self, manifest: ScenarioManifest) -> Any | None:
        for e in manifest.entities:
            if e.id == self.sut_id:
                return e
        return next((e for e in manifest.entities if e.kind in _VEHICLES), None)

    def sees(self, manifest: ScenarioManifest) -> tuple[Any | None, dict[str, bool]]:
        """The SUT entity and, per other entity id, whether the SUT sees it (LOS and range).

        Goal and waypoint markers are mission knowledge, not sensed, and are left out.
        """
        sut = self._sut(manifest)
        # mission markers (goal, waypoints) are known, not sensed: they are not counted
        others = [
            e
            for e in manifest.entities
            if (sut is None or e.id != sut.id) and e.kind not in _MARKERS
        ]
        if sut is None or not others:
            return sut, {e.id: False for e in others}
        if self.terrain is None:
            rng = effective_range_m(self.sensor, manifest.environment)
            sx, sy = sut.position_m[:2]
            return sut, {e.id: math.dist((sx, sy), e.position_m[:2]) <= rng for e in others}
        mask = visible_entities(
            self.terrain.heightmap,
            np.asarray(sut.position_m),
            np.asarray([e.position_m for e in others]),
            self.sensor,
            manifest.environment,
        )
        return sut, {e.id: bool(m) for e, m in zip(others, mask, strict=True)}

    # drawing ------------------------------------------------------------------------------
    def render(self, manifest: ScenarioManifest) -> Image.Image:
        """Observe ``manifest`` and draw its frame (RGB, :attr:`frame_size`)."""
        self.observe(manifest)
        sut, seen = self.sees(manifest)
        env = manifest.environment
        rng = effective_range_m(self.sensor, env)
        mapimg = self._map_layer(sut, env)
        w, h = self.frame_size  # type: ignore[misc]
        frame = Image.new("RGB", (w, h), (20, 22, 28))
        frame.paste(mapimg, (0, _HEADER_PX))
        d = ImageDraw.Draw(frame)
        self._draw_trails(d, sut)
        if sut is not None:
            sx, sy = self.to_px(*sut.position_m[:2])
            r_px = rng / max(self._extent[2] - self._extent[0], 1e-9) * (self.map_w - 1)  # type: ignore[index]
            if r_px < 4 * max(w, h):
                d.ellipse((sx - r_px, sy - r_px, sx + r_px, sy + r_px), outline=(200, 220, 255))
            for e in manifest.entities:
                if seen.get(e.id):
                    ex, ey = self.to_px(*e.position_m[:2])
                    d.line((sx, sy, ex, ey), fill=_SEEN, width=1)
        for e in manifest.entities:
            self._draw_entity(d, e, is_sut=sut is not None and e.id == sut.id, seen=seen.get(e.id))
        self._draw_header(d, manifest, sut, seen, rng)
        self._draw_footer(d, h)
        return frame

    def _map_layer(self, sut: Any | None, env: Any) -> Image.Image:
        if not self.show_viewshed or sut is None or self.terrain is None:
            return self._bg  # type: ignore[return-value]
        hm = self.terrain.heightmap
        x, y = float(sut.position_m[0]), float(sut.position_m[1])
        if not hm.contains(x, y):  # the SUT is off this map: nothing to sweep from
            return self._bg  # type: ignore[return-value]
        vs = viewshed(hm, (x, y), self.sensor, env)
        vis_px = np.take(np.take(vs, self._pr, axis=0), self._pc, axis=1)
        return Image.fromarray(np.where(vis_px[..., None], self._bg_visible, self._bg_hidden))

    def _draw_trails(self, d: ImageDraw.ImageDraw, sut: Any | None) -> None:
        sut_id = sut.id if sut is not None else None
        # the SUT's trail last, so followers on the same track do not hide it
        for eid, pts in sorted(self.trails.items(), key=lambda kv: kv[0] == sut_id):
            if len(pts) < 2:
                continue
            px = [self.to_px(x, y) for x, y in pts]
            colour = _TRAIL_SUT if sut is not None and eid == sut.id else _TRAIL_OTHER
            d.line(px, fill=colour, width=2 if colour == _TRAIL_SUT else 1)

    def _draw_entity(
        self, d: ImageDraw.ImageDraw, e: Any, *, is_sut: bool, seen: bool | None
    ) -> None:
        x, y = self.to_px(*e.position_m[:2])
        colour = STATUS_COLORS.get(str(e.status), (200, 200, 200))
        r = 7 if is_sut else 6
        hollow = not is_sut and seen is False
        if e.kind == EntityKind.GOAL:
            d.ellipse((x - 8, y - 8, x + 8, y + 8), outline=(255, 255, 255), width=2)
            d.line((x - 5, y, x + 5, y), fill=(255, 255, 255))
            d.line((x, y - 5, x, y + 5), fill=(255, 255, 255))
            d.text((x + 10, y - 7), "goal", fill=(255, 255, 255), font=self._small)
        elif e.kind in _VEHICLES:
            fill = None if hollow else colour
            d.ellipse((x - r, y - r, x + r, y + r), fill=fill, outline=colour, width=2)
            if is_sut:
                d.ellipse((x - r - 3, y - r - 3, x + r + 3, y + r + 3), outline=(255, 255, 255))
                d.text((x + r + 4, y - 7), "SUT", fill=(255, 255, 255), font=self._small)
            elif seen:
                d.ellipse((x - r - 2, y - r - 2, x + r + 2, y + r + 2), outline=_SEEN, width=2)
            yaw = _yaw_rad(e)
            hx, hy = x + math.cos(yaw) * (r + 9), y - math.sin(yaw) * (r + 9)
            d.line((x, y, hx, hy), fill=(255, 255, 255), width=2)
            left = (hx - 5 * math.cos(yaw - 0.5), hy + 5 * math.sin(yaw - 0.5))
            right = (hx - 5 * math.cos(yaw + 0.5), hy + 5 * math.sin(yaw + 0.5))
            d.polygon([(hx, hy), left, right], fill=(255, 255, 255))
            fuel = max(0.0, min(100.0, float(e.fuel_pct)))
            fc = (60, 200, 80) if fuel > 50 else (240, 170, 30) if fuel > 20 else (230, 50, 40)
            bx, by = x - 11, y - r - 9
            d.rectangle((bx, by, bx + 22, by + 4), fill=(20, 20, 20), outline=(0, 0, 0))
            if fuel > 0:
                d.rectangle((bx + 1, by + 1, bx + 1 + 20 * fuel / 100.0, by + 3), fill=fc)
        else:
            shape = {
                EntityKind.SUPPLY_DEPOT: ((60, 150, 255), "depot"),
                EntityKind.THREAT: ((230, 40, 40), "threat"),
                EntityKind.OBSTACLE: ((150, 150, 150), None),
                EntityKind.WAYPOINT: ((220, 220, 220), None),
            }.get(e.kind, ((200, 200, 200), None))
            c, label = shape
            if e.kind == EntityKind.THREAT:
                pts = [(x, y - 8), (x - 7, y + 6), (x + 7, y + 6)]
                d.polygon(pts, fill=None if hollow else c, outline=c)
            else:
                d.rectangle((x - 6, y - 6, x + 6, y + 6), fill=None if hollow else c, outline=c)
            if seen:
                d.rectangle((x - 9, y - 9, x + 9, y + 9), outline=_SEEN, width=2)
            if label:
                d.text((x + 9, y - 7), label, fill=c, font=self._small)

    def _draw_header(
        self,
        d: ImageDraw.ImageDraw,
        m: ScenarioManifest,
        sut: Any | None,
        seen: dict[str, bool],
        rng: float,
    ) -> None:
        env = m.environment
        threat = str(env.threat_level)
        tc = THREAT_COLORS.get(threat, (200, 200, 200))
        d.rectangle((0, 0, self.map_w, _HEADER_PX - 1), fill=(20, 22, 28))
        d.rectangle((6, 6, 132, 26), fill=tc)
        d.text((12, 8), f"THREAT {threat}", fill=(0, 0, 0), font=self._font)
        line1 = f"tick {m.tick}   t {m.sim_time_s:.1f} s   {m.scenario_id}"
        d.text((142, 8), line1, fill=(235, 235, 235), font=self._font)
        n_seen = sum(seen.values())
        sut_txt = (
            f"SUT {sut.id}: sees {n_seen}/{len(seen)}   fuel {sut.fuel_pct:.0f}%  {sut.status}"
            if sut is not None
            else "no SUT vehicle in manifest"
        )
        line2 = (
            f"visibility {env.visibility_m:.0f} m  fog {env.fog_density:.2f}  "
            f"range {rng:.0f} m   {sut_txt}"
        )
        d.text((6, 28), line2, fill=(200, 205, 215), font=self._small)

    def _draw_footer(self, d: ImageDraw.ImageDraw, h: int) -> None:
        y = h - _FOOTER_PX + 5
        x = 6
        for name, c in STATUS_COLORS.items():
            d.ellipse((x, y, x + 10, y + 10), fill=c)
            d.text((x + 14, y - 1), name, fill=(220, 220, 220), font=self._small)
            x += 26 + 8 * len(name)
        d.ellipse((x, y, x + 10, y + 10), outline=(220, 220, 220), width=2)
        d.text((x + 14, y - 1), "unseen entity", fill=(220, 220, 220), font=self._small)
        x += 110
        if self.show_viewshed:
            d.rectangle((x, y, x + 10, y + 10), fill=(45, 45, 45), outline=(120, 120, 120))
            d.text((x + 14, y - 1), "hidden from SUT", fill=(220, 220, 220), font=self._small)


# ------------------------------------------------------------------------------------------
# session: validation, counting, frames
# ------------------------------------------------------------------------------------------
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


# ------------------------------------------------------------------------------------------
# sources
# ------------------------------------------------------------------------------------------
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
    from mjtestbed.recording import read_manifests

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
    ``tick``, as :mod:`mjtestbed.recording` logs it (for tests and for converting JSONL logs).
    """
    import rerun as rr

    from mjtestbed.recording import MANIFEST_PATH, TIMELINE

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
