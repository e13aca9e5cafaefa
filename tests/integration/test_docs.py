"""docs/results.md stays true: a fresh run's metrics.json keys and features.csv columns
are the documented ones."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from gradedge.experiments.config import ExperimentConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "results.md"


def _section(title: str) -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def _table(title: str) -> list[tuple[list[str], list[str]]]:
    """(keys of the first column, the other cells) of each row of a section's table."""
    rows = []
    for line in _section(title).splitlines():
        if not line.startswith("| `"):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.append((re.findall(r"`([^`]+)`", cells[0]), cells[1:]))
    return rows


def _documented(title: str, run: str) -> set[str]:
    return {k for keys, cells in _table(title) for k in keys if cells[0] in (run, "both")}


@pytest.fixture(scope="module")
def sim_metrics(tmp_path_factory):
    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.pipeline.output import write_result
    from gradedge.experiments.run_config import RunConfig

    out = tmp_path_factory.mktemp("run")
    result = run_experiment(RunConfig(ExperimentConfig(scene="small", chance_draws=3)))
    write_result(result, out, figures=False)
    return result.metrics(), out


def test_top_level_keys_of_a_simulated_run(sim_metrics):
    metrics, _ = sim_metrics
    assert set(metrics) == _documented("`metrics.json`, top level", "simulated")


def test_top_level_keys_of_a_log_run(tmp_path):
    import gradedge.io as gio
    from gradedge.experiments.pipeline.log_run import run_log_repeatability
    from tests.integration.test_real import make_scans

    log = tmp_path / "room.log"
    gio.write_carmen(log, make_scans(), no_return_code=81.91)
    metrics = run_log_repeatability(log, ExperimentConfig(chance_draws=3)).metrics()
    assert set(metrics) == _documented("`metrics.json`, top level", "log")
    row = set(metrics["by_radius"][0])
    assert row == _row_keys() | {"spread"}


def _row_keys(plain_only=False) -> set[str]:
    keys = set(re.findall(r"`([^`]+)`", _section("`by_radius` rows"))) - {"spread", "by_radius"}
    if plain_only:
        keys = {k for k in keys if "gain" not in k and not k.startswith("null")}
    return keys


def test_by_radius_and_variant_rows(sim_metrics):
    metrics, _ = sim_metrics
    assert [set(r) for r in metrics["by_radius"]] == [_row_keys()] * len(metrics["by_radius"])
    for v in metrics["variants"].values():
        assert set(v["by_radius"][0]) == _row_keys(plain_only=True)


def test_truth_keys(sim_metrics):
    metrics, _ = sim_metrics
    truth = metrics["truth"]
    documented = {k for keys, _ in _table("`truth` (simulated runs)") for k in keys}
    assert set(truth) == documented
    point_keys = set(re.findall(r"`([^`]+)`", _section("`truth` (simulated runs)").split("`points`")[1]
                                .split("\n")[0]))
    assert all(set(p) == point_keys for p in truth["points"])
    curve_line = [line for line in _section("`truth` (simulated runs)").splitlines() if line.startswith("| `curve`")]
    curve_keys = set(re.findall(r"`([^`]+)`", curve_line[0].split("|")[2]))
    assert all(set(c) == curve_keys for c in truth["curve"])


def test_features_csv_columns(sim_metrics):
    _, out = sim_metrics
    with open(out / "features.csv", newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    documented = [k for keys, _ in _table("`features.csv`") for k in keys]
    assert header == documented


SCENES_DOC = Path(__file__).resolve().parents[2] / "docs" / "scenes.md"


def _scenes_section(title: str) -> list[list[str]]:
    text = SCENES_DOC.read_text(encoding="utf-8")
    start = text.index(f"## {title}")
    end = text.find("\n## ", start + 1)
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text[start:end if end > 0 else None].splitlines()
            if line.startswith("| `")]
    return rows


def test_scene_doc_lists_every_kind_with_its_label():
    from gradedge.scenes import KINDS

    rows = _scenes_section("Kinds")
    assert {r[0].strip("`"): r[1] for r in rows} == {k: kind.label for k, kind in KINDS.items()}


def test_scene_doc_limits_are_the_code_limits():
    from gradedge.scenes import limits, meshes

    rows = {r[0].strip("`"): float(r[1]) for r in _scenes_section("Limits")}
    code = {name: float(getattr(limits, name)) for name in limits.__all__}
    code.update({name: float(getattr(meshes, name)) for name in ("MAX_FILE_BYTES", "MAX_FILE_TRIANGLES")})
    assert rows == code


def test_compare_csv_and_paired_csv_columns():
    from gradedge.experiments.tools.compare import COLUMNS, PAIRED_COLUMNS

    documented = [[k for keys, _ in rows for k in keys] for rows in _tables("`gradedge compare`")]
    assert documented == [list(COLUMNS), list(PAIRED_COLUMNS)]


def _tables(title: str) -> list[list[tuple[list[str], list[str]]]]:
    """:func:`_table` of each table of a section, in order."""
    tables, rows = [], None
    for line in _section(title).splitlines():
        if line.startswith("| column |"):
            rows = []
            tables.append(rows)
        elif line.startswith("| `") and rows is not None:
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.append((re.findall(r"`([^`]+)`", cells[0]), cells[1:]))
    return tables
