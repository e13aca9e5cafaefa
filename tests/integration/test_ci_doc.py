"""docs/ci.md's workflow file: every gradedge step it runs passes on this tree."""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

from gradedge.experiments import cli

ROOT = Path(__file__).resolve().parents[2]
WORKFLOW = ROOT / "docs" / "ci" / "regression.yml"


def _steps() -> list[list[str]]:
    text = WORKFLOW.read_text(encoding="utf-8")
    return [shlex.split(m) for m in re.findall(r"^\s*- run: gradedge (.+)$", text, flags=re.M)]


def test_the_workflow_runs_the_golden_checks():
    steps = _steps()
    assert len(steps) >= 2 and all(s[0] == "check" and "--golden" in s for s in steps)
    assert "docs/ci/regression.yml" in (ROOT / "docs" / "ci.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("argv", _steps(), ids=lambda a: Path(a[a.index("--golden") + 1]).stem)
def test_each_workflow_step_passes(argv, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)  # the workflow runs from the clone's root
    code = cli.main(argv)
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "metrics hold" in out
    assert os.path.isfile(argv[argv.index("--golden") + 1])
