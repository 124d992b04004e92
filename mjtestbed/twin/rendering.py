"""Frames of a twin: the map with the SUT's viewshed, entities, trails and a header."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mjtestbed.enums import OperationalStatus, ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.icd import EntityKind, ScenarioManifest
from mjtestbed.sensing import SensorParams, effective_range_m, viewshed, visible_entities
from mjtestbed.twin.terrain import TwinTerrain, background_rgb

__all__ = ["STATUS_COLORS", "THREAT_COLORS", "TwinRenderer"]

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


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType
        return ImageFont.load_default()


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
            self._setup(terrain.heightmap.extent_m, background_rgb(terrain))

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
