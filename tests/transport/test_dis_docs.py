"""The examples of docs/dis.md run: its TOML blocks validate, its Python block executes."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.terrain.geo import GeoConfig
from mjtestbed.transport.dis import load_dis_settings

DOC = Path(__file__).resolve().parents[2] / "docs" / "dis.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)


def test_dis_settings_example_loads(tmp_path):
    (settings_toml,) = [b for b in blocks("toml") if "heartbeat_s" in b]
    path = tmp_path / "dis.toml"
    path.write_text(settings_toml)
    s = load_dis_settings(path, site=None)
    assert (s.exercise, s.site, s.application) == (3, 42, 7)
    assert s.entity_type("truck", "WHEELED_VEHICLE").category == 6
    assert s.entity_type("vehicle-0", "TRACKED_VEHICLE").as_tuple() == (1, 1, 225, 9, 0, 0, 0)
    assert load_dis_settings(path, site=9).site == 9  # a flag wins over the file


def test_geo_config_example_validates():
    (geo_toml,) = [b for b in blocks("toml") if "[terrain.geo]" in b]
    cfg = GeoConfig.model_validate(tomllib.loads(geo_toml)["terrain"]["geo"])
    assert (cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_alt_m) == (48.5, -123.25, 12.0)


def test_python_example_runs():
    (code,) = [b for b in blocks("python") if "GeoReference" in b]
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)  # our own documentation
    np.testing.assert_allclose(scope["back"], [[120.0, -40.0, 310.0]], atol=1e-6)
    assert float(scope["lat"]) == pytest.approx(48.5, abs=0.01)
