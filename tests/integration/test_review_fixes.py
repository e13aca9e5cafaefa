"""What a run's config says reaches every score, and what a source cannot use is refused."""

from __future__ import annotations

import json

import pytest

from gradedge.experiments import cli
from gradedge.experiments.config import ConfigError
from gradedge.experiments.pipeline.experiment import run_experiment
from gradedge.experiments.run_config import load_run_config


def test_the_feature_placement_reaches_the_protocol():
    base = ["protocol.repeats=2", "protocol.draws=20", "protocol.bootstrap=100"]
    near = run_experiment(load_run_config(None, base, scene="built_up")).metrics()
    far = run_experiment(load_run_config(None, base + ["features.side=\"far\""], scene="built_up")).metrics()
    assert near["repeatability"]["headline"] != far["repeatability"]["headline"]
    assert near["truth"]["own"]["matched"] != far["truth"]["own"]["matched"]


def test_the_3d_run_takes_gaps_from_its_config():
    base = ["protocol.enabled=false", "experiment.chance_draws=5"]
    on = run_experiment(load_run_config(None, base, scene="small", sensor="vlp16")).metrics()
    off = run_experiment(load_run_config(None, base + ["features.gaps=false"], scene="small", sensor="vlp16")).metrics()
    assert on["features_per_pose"] != off["features_per_pose"]


def test_tables_a_source_cannot_use_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"\[sensor\].*log brings its own scans"):
        load_run_config(None, ['sensor.preset="vlp16"'], log=str(tmp_path / "x.log"))
    with pytest.raises(ConfigError, match=r"\[ladar\] is the 2-D ladar"):
        load_run_config(None, ["ladar.range_max=5.0"], log=str(tmp_path / "x.log"))
    with pytest.raises(ConfigError, match=r"\[ladar\] is the 2-D ladar"):
        load_run_config(None, ["ladar.range_max=5.0"], scene="small", sensor="vlp16")
    with pytest.raises(ConfigError, match="at most 1000"):
        load_run_config(None, ["protocol.repeats=5000"])


def test_sensor_flags_on_a_2d_run_name_the_flags(tmp_path, capsys):
    assert cli.main(["repeatability", "--scene", "small", "--sensor-height", "3", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--sensor-height and --backend are for a multi-beam sensor" in err and "--set" not in err


def test_a_log_run_saves_its_log_by_an_absolute_path(tmp_path, monkeypatch, capsys):
    import gradedge.io as gio
    from tests.integration.test_real import make_scans

    gio.write_carmen(tmp_path / "room.log", make_scans(), no_return_code=81.91)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["-q", "repeatability", "--log", "room.log", "--no-figures", "--set", "protocol.draws=20",
                     "--set", "protocol.bootstrap=100", "--out", "runs"]) == 0
    saved = load_run_config(tmp_path / "runs" / "latest" / "config.toml")
    assert saved.log == str((tmp_path / "room.log").resolve())
    # a golden blessed from it records the log's hash and runs from another folder
    assert cli.main(["-q", "check", "runs/latest", "--golden", "g.toml", "--update"]) == 0
    golden = (tmp_path / "g.toml").read_text(encoding="utf-8")
    assert "log_sha256" in golden
    monkeypatch.chdir(tmp_path.parent)
    assert cli.main(["check", "--golden", str(tmp_path / "g.toml"), "--quiet"]) == 0, capsys.readouterr().err
    assert "metrics hold" in capsys.readouterr().out


def test_twin_refuses_too_few_scans_naming_the_flag(tmp_path, capsys):
    (tmp_path / "x.log").write_text("", encoding="utf-8")
    assert cli.main(["twin", str(tmp_path / "x.log"), "--max-scans", "0", "--out", str(tmp_path)]) == 2
    assert "--max-scans 0" in capsys.readouterr().err


def test_paired_intervals_do_not_depend_on_the_other_detectors():
    from gradedge.experiments.tools.compare import compare_scene

    config = load_run_config(None, ["protocol.repeats=3", "protocol.draws=20", "protocol.bootstrap=200",
                                    "experiment.chance_draws=3"], scene="built_up")
    two = compare_scene(config, ["gradient", "range_jump"]).paired
    three = compare_scene(config, ["planar", "gradient", "range_jump"]).paired
    pick = lambda rows: next(p for p in rows if (p["detector_a"], p["detector_b"]) == ("gradient", "range_jump"))
    assert json.dumps(pick(two)) == json.dumps(pick(three))
