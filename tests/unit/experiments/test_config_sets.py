"""``--set`` against a config file: the same keys, the same result."""

import math

import pytest

from gradedge.experiments.config import LADAR_DEG_KEYS, ConfigError, apply_sets, load_config


def test_ladar_deg_keys_of_config_are_the_simulators():
    from gradedge.sim import ladar

    assert LADAR_DEG_KEYS == ladar._DEG_KEYS


@pytest.mark.parametrize("key, value, field", [("angle_increment_deg", 0.5, "angle_increment"),
                                               ("fov_deg", 180, "fov"), ("angle_min_deg", -90, "angle_min")])
def test_set_ladar_angle_in_degrees_as_in_a_file(tmp_path, key, value, field):
    # the resolved table holds every angle in radians: the _deg key replaces it
    by_set = load_config(None, [f"ladar.{key}={value}"]).ladar_config()
    path = tmp_path / "c.toml"
    path.write_text(f"[ladar]\n{key} = {value}\n", encoding="utf-8")
    by_file = load_config(path).ladar_config()
    assert getattr(by_set, field) == getattr(by_file, field) == math.radians(value)
    assert by_set == by_file
    # on top of a file that gives the angle in the other unit, too
    path.write_text(f"[ladar]\n{field} = 0.1\n", encoding="utf-8")
    assert getattr(load_config(path, [f"ladar.{key}={value}"]).ladar_config(), field) == math.radians(value)
    path.write_text(f"[ladar]\n{key} = 1.0\n", encoding="utf-8")
    assert getattr(load_config(path, [f"ladar.{field}=0.1"]).ladar_config(), field) == 0.1


def test_set_ladar_angle_in_both_units_is_refused():
    with pytest.raises(ConfigError, match=r"--set ladar.fov and ladar.fov_deg: expected one of them"):
        apply_sets({}, ["ladar.fov=3.0", "ladar.fov_deg=180"])


def test_sweep_grid_of_a_ladar_deg_key(tmp_path):
    from gradedge.experiments.tools.sweep.points import expand_trials
    from gradedge.experiments.tools.sweep.spec import load_spec

    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nscene = "small"\n[sweep.grid]\n"ladar.fov_deg" = [90.0, 180.0]\n'
                    '"ladar.angle_increment_deg" = [0.5]\n', encoding="utf-8")
    trials = expand_trials(load_spec(spec))
    assert sorted(t.config["ladar"]["fov"] for t in trials) == [math.radians(90.0), math.radians(180.0)]
    assert {t.config["ladar"]["angle_increment"] for t in trials} == {math.radians(0.5)}


def test_set_a_noise_preset_or_another_model_as_in_a_file(tmp_path):
    # ladar.noise=NAME takes the preset whole; ladar.noise.model=OTHER drops the old
    # model's parameters (the amcw k of the default table would be unknown to tof)
    from gradedge.sim.noise_models import TofNoise

    path = tmp_path / "c.toml"
    path.write_text('[ladar]\nnoise = "tof"\n', encoding="utf-8")
    assert load_config(None, ["ladar.noise=tof"]).ladar_config().noise == load_config(path).ladar_config().noise \
        == TofNoise()
    by_model = load_config(None, ["ladar.noise.model=tof", "ladar.noise.sigma0=0.01"]).ladar_config().noise
    assert by_model == TofNoise(sigma0=0.01)
    kept = load_config(None, ["ladar.noise.model=amcw", "ladar.noise.sigma0=0.004"]).ladar_config().noise
    assert kept.name == "amcw" and kept.sigma0 == 0.004  # the same model keeps its table
    # a preset named in a --set or a file is refined by the keys set after it
    refined = load_config(None, ["ladar.noise=tof", "ladar.noise.sigma0=0.01"]).ladar_config().noise
    assert refined == TofNoise(sigma0=0.01)
    assert load_config(path, ["ladar.noise.sigma0=0.01"]).ladar_config().noise == TofNoise(sigma0=0.01)
    with pytest.raises(ConfigError, match="unknown model 'nosuch'"):
        load_config(None, ["ladar.noise=nosuch"]).ladar_config()


@pytest.mark.parametrize("sets, words", [
    # the ladar cast such a scan, and the detector then refused it mid-run, naming no key
    (["ladar.angle_increment=0.6"], "--set: [ladar]: angle_increment: expected below π/6 = 0.5236 rad"),
    (["ladar.angle_increment_deg=30"], "--set: [ladar]: angle_increment_deg: expected below 30° between samples "
                                       "(the detectors' bound), got 30"),
    # either limit may be the wrong one: both are named
    (["ladar.range_min=100"], "range_min must be below range_max: got range_min 100.0 and range_max 60.0"),
    (["ladar.range_max=0.2"], "range_min must be below range_max: got range_min 0.5 and range_max 0.2"),
])
def test_a_ladar_no_detector_can_take_is_refused_naming_its_keys(sets, words):
    with pytest.raises(ConfigError) as info:
        load_config(None, sets)
    assert words in str(info.value)
    assert load_config(None, ["ladar.angle_increment_deg=29.9"]).ladar_config().angle_increment < math.pi / 6


def test_a_seed_no_toml_can_hold_is_refused():
    assert load_config(None, ["experiment.seed=9223372036854775807"]).seed == 2**63 - 1
    from gradedge.experiments.config import ExperimentConfig

    with pytest.raises(ConfigError, match=r"\[experiment\]: seed: expected at most 2\*\*63 - 1"):
        ExperimentConfig(seed=2**63)


def test_a_files_bad_ladar_is_named_by_the_file_with_or_without_sets(tmp_path):
    # with a --set (or a flag made one) the file's name was lost
    from gradedge.experiments.run_config import load_run_config

    path = tmp_path / "c.toml"
    path.write_text("[ladar]\nrange_min = 100.0\n", encoding="utf-8")
    for sets in ([], ["detector.name=range_jump"]):
        with pytest.raises(ConfigError) as info:
            load_run_config(path, sets)
        assert str(info.value).startswith(f"{path}: [ladar]: range_min must be below range_max"), info.value


@pytest.mark.parametrize("key", ["ladar.range_max=30", "ladar.noise.sigma0=0.01"])
def test_a_ladar_key_on_a_multi_beam_run_is_refused_as_such(key):
    # a noise key without its model failed as an unknown noise model None
    from gradedge.experiments.run_config import load_run_config

    with pytest.raises(ConfigError, match=r"\[ladar\] is the 2-D ladar of a scene run; a \[sensor\] run uses its preset"):
        load_run_config(None, [key], scene="outdoor_3d", sensor="vlp16")


def _saved(tmp_path, sets=()):
    """A run config as a run saves it (resolved: every [ladar] and [windows] value written
    out), then read back as ``--config`` would."""
    from gradedge.experiments.config import dump_toml as toml_dumps
    from gradedge.experiments.run_config import load_run_config

    path = tmp_path / "saved.toml"
    path.write_text(toml_dumps(load_run_config(None, list(sets), scene="small").to_dict()), encoding="utf-8")
    return path


@pytest.mark.parametrize("sets", [["ladar.fov_deg=180"], ["ladar.fov=2.0"], ["ladar.noise=ideal"],
                                  ["ladar.beam_divergence=0"], ["ladar.noise=ideal", "ladar.fov_deg=90"]])
def test_a_set_on_a_saved_config_gives_what_it_gives_on_the_defaults(tmp_path, sets):
    # the saved table holds angle_min = -π (the default 360°), beam_divergence 3 mrad and
    # 5 sub-rays (AMCW): each follows what it follows again, as on the defaults
    from gradedge.experiments.run_config import load_run_config

    on_defaults = load_run_config(None, sets, scene="small").experiment.ladar_config()
    on_saved = load_run_config(_saved(tmp_path), sets).experiment.ladar_config()
    assert on_saved == on_defaults
    if "ladar.fov_deg=180" in sets:
        assert on_saved.angle_min == -math.pi / 2  # the front half, not the rear one (-π)
    if "ladar.noise=ideal" in sets:
        assert (on_saved.beam_divergence, on_saved.sub_rays) == (0.0, 1)


def test_a_value_of_the_configs_own_stays_when_what_it_would_follow_changes(tmp_path):
    from gradedge.experiments.run_config import load_run_config

    saved = _saved(tmp_path, ["ladar.angle_min_deg=-30", "ladar.beam_divergence=0.005"])
    got = load_run_config(saved, ["ladar.fov_deg=180", "ladar.noise=gaussian"]).experiment.ladar_config()
    assert got.angle_min == math.radians(-30) and got.beam_divergence == 0.005 and got.sub_rays == 5
    # and a follower set beside its source is the value set
    got = load_run_config(_saved(tmp_path), ["ladar.fov_deg=180", "ladar.angle_min=0.0"]).experiment.ladar_config()
    assert (got.fov, got.angle_min) == (math.pi, 0.0)


def test_a_window_size_set_on_a_saved_log_config_keeps_its_windows_apart(tmp_path, fr079):
    from gradedge.experiments.config import dump_toml as toml_dumps
    from gradedge.experiments.run_config import load_run_config

    path = tmp_path / "log.toml"
    path.write_text(toml_dumps(load_run_config(None, log=str(fr079)).to_dict()), encoding="utf-8")
    got = load_run_config(path, ["windows.window=10"]).windows
    assert (got.window, got.stride) == (10, load_run_config(None, ["windows.window=10"], log=str(fr079)).windows.stride)
    assert got.stride == 10
    overlapping = tmp_path / "overlap.toml"
    overlapping.write_text(toml_dumps(load_run_config(None, ["windows.stride=2"], log=str(fr079)).to_dict()),
                           encoding="utf-8")
    assert load_run_config(overlapping, ["windows.window=10"]).windows.stride == 2  # its own stride stays


def test_an_update_rule_for_a_detector_without_one_is_refused_by_name():
    from gradedge.experiments.config import DetectorConfig

    for name in ("planar", "range_jump"):
        with pytest.raises(ConfigError, match=rf"detector '{name}' has no update rule; update applies to "
                                              r"gradient, unscented"):
            load_config(None, [f"detector.name={name}", "detector.update=nearer"])
    # the default ("both", what a file without the key reads as) stays accepted, and is not saved
    assert "update" not in load_config(None, ["detector.name=planar"]).to_dict()["detector"]
    assert load_config(None, ["detector.update=nearer"]).to_dict()["detector"]["update"] == "nearer"
    assert DetectorConfig("unscented", update="nearer").kwargs()["update"] == "nearer"


def test_another_detector_keeps_the_update_rule_only_where_it_has_one():
    base = load_config(None, ["detector.update=nearer"])
    assert base.replace(detector={"name": "unscented"}).detector.update == "nearer"
    planar = base.replace(detector={"name": "planar"}).detector
    assert planar.update == "both" and "update" not in planar.table()
    # and by --set, as a sweep over detector.name does on a saved config's tables
    tables = apply_sets(base.to_dict(), ["detector.name=planar"])
    assert "update" not in tables["detector"]
    assert apply_sets(base.to_dict(), ["detector.name=unscented"])["detector"]["update"] == "nearer"


@pytest.mark.parametrize("key, named", [("experiment.scene=wall", None), ("experiment.truth_tolerance=5", None),
                                        ("protocol.repeats=3", None), ("protocol={repeats=3}", "protocol.repeats"),
                                        ('experiment={scene="wall", seed=0}', "experiment.scene")])
def test_a_set_that_a_log_run_would_not_read_is_refused(key, named, fr079):
    from gradedge.experiments.run_config import load_run_config

    with pytest.raises(ConfigError, match=rf"--set {named or key.split('=')[0]}: a log run does not read it"):
        load_run_config(None, [key], log=str(fr079))
    load_run_config(None, [key], scene="small")  # a scene run reads it


def test_a_saved_config_with_an_update_rule_its_detector_lacks_still_runs(tmp_path, caplog):
    # an earlier version saved update for every detector, "nearer" carried over from a base:
    # such a file reruns (with a warning), and what it saves again has no update
    path = tmp_path / "old.toml"
    path.write_text('[detector]\nname = "planar"\nupdate = "nearer"\n', encoding="utf-8")
    with caplog.at_level("WARNING", logger="gradedge"):
        config = load_config(path)
    assert config.detector.update == "both" and "update" not in config.to_dict()["detector"]
    assert "[detector] update = 'nearer' ignored: detector 'planar' has no update rule" in caplog.text


def test_a_sweep_of_the_update_rule_beside_a_detector_without_one_is_refused_at_once(tmp_path):
    from gradedge.experiments.tools.sweep.spec import SweepError, load_spec

    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nscene = "small"\n[sweep.grid]\n"detector.name" = ["gradient", "planar"]\n'
                    '"detector.update" = ["both", "nearer"]\n', encoding="utf-8")
    with pytest.raises(SweepError, match=r"detector.name = \"planar\" with detector.update = \"nearer\": .*"
                                         r"has no update rule"):
        load_spec(spec)
    spec.write_text('[sweep]\nscene = "small"\n[sweep.grid]\n"detector.name" = ["gradient", "unscented"]\n'
                    '"detector.update" = ["both", "nearer"]\n', encoding="utf-8")
    assert len(load_spec(spec).params) == 2


@pytest.mark.parametrize("table, words", [({"detectors": "gradient"}, "expected a list of strings"),
                                          ({"sets": [3]}, "expected a list of strings"),
                                          ({"names": []}, "unknown key; expected detectors or sets")])
def test_a_bad_compare_table_is_named(table, words):
    from gradedge.experiments.run_config import RunConfig

    with pytest.raises(ConfigError, match=words):
        RunConfig.from_dict({"compare": table}, source="c.toml")
