"""The campaign task function: faults are outcomes and violations, never a crash."""

from __future__ import annotations

import json
import math

from mjtestbed.campaigns.campaign import Campaign, CampaignSettings
from mjtestbed.campaigns.space import parse_space
from mjtestbed.sut.remote import close_worker_suts


def test_sut_that_never_connects_is_a_violation_of_every_case(tmp_path):
    space = parse_space(
        {
            "name": "fault",
            "physics": "kinematic",
            "overrides": {"mission.max_ticks": 50},
            "parameters": [
                {"name": "p", "key": "logistics.interdiction_rate", "low": 0, "high": 0.5}
            ],
            "requirements": [{"name": "fuel", "formula": "always (fuel_pct >= 1)"}],
        }
    )
    # a real ZeroMQ endpoint that no SUT ever connects to
    link = {"endpoint": "tcp://127.0.0.1:0", "connect_timeout_s": 0.3}
    settings = CampaignSettings(method="random", budget=2, sut_link=link)
    try:
        summary = Campaign(space, None, settings, tmp_path).run(workers=1, progress=False)
    finally:
        close_worker_suts()
    assert summary["violations"] == 2
    assert summary["modes"] == {"SUT fault: connect_timeout": 2}
    rows = [json.loads(x) for x in (tmp_path / "cases.jsonl").read_text().splitlines()]
    assert all(r["outcome"] == "SUT_FAULT" and r["robustness"] == -math.inf for r in rows)
    assert rows[0]["clause"] == "the episode ended before its first tick"
    assert "SUT fault: connect_timeout" in (tmp_path / "report.md").read_text()
