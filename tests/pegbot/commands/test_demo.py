"""`pegbot demo` writes its report and files."""

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_demo_writes_report(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "pegbot", "demo", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["success"] is True
    assert set(report["files"]) >= {"report.json", "preview.html", "camera.png", "plan.png"}
    for name in report["files"]:
        assert (tmp_path / name).stat().st_size > 1000
    assert "wrote" in r.stdout
