"""ConstraintManager: threat tables, friction engagement, snapshots for the manifest."""

import pytest

from mjtestbed.enums import ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.icd import ActiveConstraints
from mjtestbed.logistics import ConstraintConfig, ConstraintManager


def test_shipped_table_permissive_low_and_engaged_high():
    cm = ConstraintManager()
    assert cm.threat_level is ThreatLevel.LOW
    assert not cm.interdiction_engaged and cm.interdiction_p == 0.0
    cm.set_threat("HIGH")
    snap = cm.snapshot()
    assert snap.interdiction_engaged and snap.interdiction_p == pytest.approx(0.4)
    assert snap.latency_ticks == 50 and snap.speed_limit_factor == pytest.approx(0.75)
    assert snap.fuel_leak_pct_per_tick > 0.0
    icd = snap.to_icd()
    assert isinstance(icd, ActiveConstraints) and icd.interdiction_rate == pytest.approx(0.4)


def test_logistics_friction_engages_interdiction_at_any_level():
    cm = ConstraintManager()
    cm.engage_friction()
    assert cm.interdiction_engaged and cm.interdiction_p == pytest.approx(0.1)  # LOW row
    cm.shift_threat(+1)
    assert cm.interdiction_p == pytest.approx(0.2)  # ELEVATED row
    cm.engage_friction(0.55)
    assert cm.interdiction_p == pytest.approx(0.55)  # explicit p overrides the table
    cm.release_friction()
    assert not cm.interdiction_engaged and cm.interdiction_p == 0.0
    assert cm.shift_threat(+5) is ThreatLevel.HIGH and cm.shift_threat(-9) is ThreatLevel.LOW
    with pytest.raises(ConfigError, match=r"interdiction_p=1.5 is outside"):
        cm.engage_friction(1.5)
    with pytest.raises(ConfigError, match="threat_level='SEVERE' is not one of"):
        cm.set_threat("SEVERE")


def test_table_from_toml_checks_levels_and_ranges(tmp_path):
    good = tmp_path / "c.toml"
    good.write_text(
        'initial_level = "ELEVATED"\nengaged_levels = ["ELEVATED", "HIGH"]\n'
        + "".join(
            f"[levels.{lv}]\ninterdiction_p = {p}\nlatency_ticks = 9\n"
            for lv, p in (("LOW", 0.0), ("ELEVATED", 0.3), ("HIGH", 0.6))
        )
    )
    cm = ConstraintManager.from_toml(good)
    assert cm.threat_level is ThreatLevel.ELEVATED and cm.interdiction_p == pytest.approx(0.3)
    bad = tmp_path / "bad.toml"
    bad.write_text("[levels.LOW]\ninterdiction_p = 1.2\n")
    with pytest.raises(ConfigError, match=r"levels\.LOW\.interdiction_p"):
        ConstraintConfig.from_toml(bad)
    bad.write_text("[levels.LOW]\ninterdiction_p = 0.1\n")
    with pytest.raises(ConfigError, match="missing"):
        ConstraintConfig.from_toml(bad)
