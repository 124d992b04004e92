"""The README's lockstep example is a working SUT: run as written, it completes an episode."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from mjtestbed.kernel import run_episode
from mjtestbed.sut.remote import SutLink

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_example_sut_drives_an_episode(tmp_path, direct_config):
    text = README.read_text(encoding="utf-8")
    code = re.search(r"<!-- lockstep-example -->\n```python\n(.*?)```", text, re.S).group(1)
    script = tmp_path / "my_sut.py"
    script.write_text(code)
    link = SutLink(cmd=f"{sys.executable} {script} {{endpoint}}", deadline_s=2.0)
    summary = run_episode(direct_config, 3, sut_link=link)
    assert summary.sut == "go_to_goal"
    assert summary.outcome.value == "COMPLETED", summary.reason
