"""The scripts of docs/examples run as printed (small settings)."""

import runpy
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"


def test_protocol_preview_runs_and_prints_every_detector(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["protocol_preview.py", "--scene", "built_up", "--repeats", "2", "--draws", "10",
                                      "--detectors", "gradient,range_jump,null"])
    runpy.run_path(str(EXAMPLES / "protocol_preview.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("detector") and len(out) == 5  # header, three detectors, the oracle
    rows = {line.split()[0]: line for line in out[1:]}
    assert set(rows) == {"gradient", "range_jump", "null", "oracle"}
    assert "no features" in rows["null"] and "no features" not in rows["gradient"]
    assert "[" in rows["range_jump"].split("(")[0].split("]")[1]  # its paired difference against gradient
