"""gradedge compare: one row per detector on the same scans."""

import csv

import pytest

from experiments.compare import COLUMNS, compare_scene, write_compare
from experiments.config import ExperimentConfig


def test_compare_table_columns_and_files(tmp_path):
    cfg = ExperimentConfig(scene="small", chance_draws=3)
    result = compare_scene(cfg, ["gradient", "range_jump"])
    assert [r["detector"] for r in result.rows] == ["gradient", "range_jump"]
    for row in result.rows:
        assert set(row) == set(COLUMNS)
        assert row["features_per_scan"] > 0 and row["ms_per_scan"] > 0
        assert 0 <= row["precision"] <= 1 and 0 <= row["recall"] <= 1
    md, path_csv, png = write_compare(result, tmp_path)
    text = md.read_text()
    assert "| gradient |" in text and "| range_jump |" in text
    rows = list(csv.DictReader(path_csv.open()))
    assert [r["detector"] for r in rows] == ["gradient", "range_jump"]
    assert png.stat().st_size > 5000


def test_compare_unknown_detector():
    with pytest.raises(ValueError, match="known detectors"):
        compare_scene(ExperimentConfig(scene="small"), ["gradient", "sobel"])


def test_compare_rows_equal_the_single_runs():
    """The compare row of a detector is the repeatability run of that detector."""
    from experiments.repeatability import run_repeatability

    cfg = ExperimentConfig(scene="small", chance_draws=3)
    row = compare_scene(cfg, ["planar"]).rows[0]
    m = run_repeatability(cfg.replace(detector={"name": "planar"})).metrics()
    assert row["repeated_all"] == m["repeated_all"]
    assert row["chance_all"] == m["chance_repeated_all"]
    assert row["precision"] == m["truth"]["precision"]
