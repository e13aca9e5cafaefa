"""What the CLI prints of its input: no raw terminal control bytes."""

from pathlib import Path

import pytest

from gradedge.experiments import cli
from gradedge.experiments.cli.cli_helpers import printable

SMALL = Path(__file__).resolve().parents[2] / "scenes" / "small.toml"
#: A title change, a bell and a C1 CSI (colour): what a terminal would act on.
EVIL = "evil\x1b]0;pwned\x07\x9b31m"


def test_printable_escapes_c0_del_c1_but_newline_and_tab():
    assert printable("a\x1b[31mb") == "a\\x1b[31mb"
    assert printable("x\ny\tz") == "x\ny\tz"
    assert printable("\x00\r\x7f\x9b\x9f\xa0é") == "\\x00\\x0d\\x7f\\x9b\\x9f\xa0é"
    assert all(printable(chr(c)) == f"\\x{c:02x}" for c in range(0x20) if chr(c) not in "\n\t")


def _no_controls(text):
    return not any(ord(c) < 0x20 and c not in "\n\t" or 0x7f <= ord(c) < 0xa0 for c in text)


@pytest.fixture
def evil_scene(tmp_path):
    text = SMALL.read_text(encoding="utf-8").replace('name = "small"', 'name = "evil\\u001b]0;pwned\\u0007\\u009b31m"')
    assert text != SMALL.read_text(encoding="utf-8")
    path = tmp_path / "evil.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_scene_name_with_escapes_is_printed_escaped(evil_scene, tmp_path, capsys):
    code = cli.main(["repeatability", "--scene", str(evil_scene), "--quiet", "--no-figures",
                     "--set", "experiment.chance_draws=3", "--out", str(tmp_path / "r")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "scene evil\\x1b]0;pwned\\x07\\x9b31m," in out and _no_controls(out + err)


def test_a_log_line_with_escapes_is_printed_escaped(tmp_path, capsys):
    log = tmp_path / "bad.log"
    log.write_bytes(b"BAD\x1b[31mRED 1 2 3\n")
    code = cli.main(["detect", str(log), "--quiet", "--range-sigma", "0.01", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "BAD\\x1b[31mRED" in err and _no_controls(err)


def test_a_warning_with_escapes_is_printed_escaped():
    import logging

    from gradedge.experiments.cli import _OneLine

    record = logging.LogRecord("gradedge", logging.WARNING, __file__, 1, "skipped %s", ("a\x1b[2Jb",), None)
    assert _OneLine().format(record) == "gradedge: warning: skipped a\\x1b[2Jb"


PLUGIN = """
import gradedge as ge


class BadInit(ge.GradientEdgeDetector):
    def __init__(self, angle_increment, gate=16.0, range_min=0.0, range_max=60.0):
        raise ValueError("init broken")
"""


@pytest.mark.parametrize("argv, words", [
    (["repeatability", "--detector", "nosuch"], "gradedge: error: --detector: unknown detector 'nosuch'"),
    (["repeatability", "--sensor", "nosuch"], "gradedge: error: --sensor: unknown sensor preset 'nosuch'"),
    (["repeatability", "--sensor", "vlp16", "--sensor-height", "-1"], "gradedge: error: --sensor-height: expected a value > 0"),
    (["repeatability", "--sensor", "vlp16", "--sensor-height", "1e9"],
     "gradedge: error: --sensor-height: expected a height (m) of at most 10000, the scenes' extent, got 1000000000.0"),
    (["repeatability", "--detector", "badplug:BadInit"],
     "gradedge: error: --detector: detector 'badplug:BadInit' refused its parameters: init broken"),
    # a key the user did --set is the --set's; a flag and a --set of one key are refused
    (["repeatability", "--set", "detector.name=nosuch"],
     "gradedge: error: --set: [detector]: name: unknown detector 'nosuch'"),
    (["repeatability", "--detector", "planar", "--set", "detector.name=nosuch"],
     "gradedge: error: --detector and --set detector.name both set detector.name: give one of them"),
    (["repeatability", "--set", "detector.gate=-1"], "gradedge: error: --set: [detector]: gate: expected a value > 0"),
    (["repeatability", "--set", "detector.scale=2"], "gradedge: error: --set: [detector]: scale: unknown key; expected "
     "one of gate, name, params, update (a detector's own parameter goes under [detector.params]: "
     "detector.params.scale)"),
    (["compare", "--detectors", "gradient,nosuch"], "gradedge: error: unknown detector(s) nosuch"),
    (["repeatability", "--seed", "-3"], "gradedge: error: --seed: expected a value >= 0, got -3"),
    (["repeatability", "--radius", "-1"], "gradedge: error: --radius: expected a value > 0.0, got -1.0"),
    (["figures", "--seed", "-1"], "gradedge: error: --seed: expected an integer >= 0, got -1"),
    (["figures", "--detector", "nosuch"], "gradedge: error: --detector: unknown detector 'nosuch'"),
])
def test_a_refused_value_is_named_by_the_flag_that_gave_it_and_makes_no_folder(argv, words, tmp_path, capsys,
                                                                               monkeypatch):
    # flags reach the config as --set strings, and their errors once all said "--set"
    (tmp_path / "badplug.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    assert cli.main([*argv, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(words) and err.count("\n") == 1, err
    assert not out.exists()


def test_list_detectors_gives_each_summary_whole(capsys):
    # a summary that wraps over lines was cut at its first ("... same interface as")
    assert cli.main(["list", "detectors"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    assert lines["planar"].endswith("same interface as :class:`~gradedge.detector.GradientEdgeDetector`.")
    assert all(line.rstrip().endswith((".", ")")) for name, line in lines.items()), lines


@pytest.mark.parametrize("argv, words", [
    (["repeatability", "--scene", "small", "--no-figures", "--dpi", "50"], "--dpi sets the figures, and --no-figures"),
    (["repeatability", "--scene", "small", "--no-figures", "--format", "svg", "--dpi", "50"],
     "--format and --dpi set the figures"),
    (["repeatability", "--scene", "small", "--variants"], "--variants applies to a log run"),
    (["repeatability", "--scene", "small", "--sensor", "vlp16", "--variants"], "--variants applies to a log run"),
])
def test_a_flag_that_would_change_nothing_is_one_line_and_no_folder(argv, words, tmp_path, capsys):
    code = cli.main(["-q", *argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists()


def test_the_log_flags_apply_to_the_config_of_a_log_run(tmp_path, capsys, fr079):
    # --max-windows beside --config of a saved log run was refused as if no log were given
    import json

    assert cli.main(["-q", "repeatability", "--log", str(fr079), "--max-windows", "2", "--no-figures",
                     "--out", str(tmp_path / "a")]) == 0
    saved = tmp_path / "a" / "latest" / "config.toml"
    assert cli.main(["-q", "repeatability", "--config", str(saved), "--max-windows", "3", "--no-figures",
                     "--out", str(tmp_path / "b")]) == 0
    assert json.loads((tmp_path / "b" / "latest" / "metrics.json").read_text())["n_windows"] == 3
    capsys.readouterr()
    assert cli.main(["-q", "repeatability", "--scene", "small", "--max-windows", "3", "--no-figures",
                     "--out", str(tmp_path / "c")]) == 2
    assert "--max-windows only apply to real logs" in capsys.readouterr().err


@pytest.mark.parametrize("extra, words", [
    (["--gate", "4", "--set", "detector.name=planar"], "--set detector.name with --gate"),
    (["--update", "nearer", "--set", "detector.name=planar"], "--set detector.name with --update"),
    (["--gate", "9", "--set", "detector.gate=25"], "--gate and --set detector.gate both set detector.gate"),
])
def test_detect_refuses_a_flag_that_a_set_would_drop(extra, words, tmp_path, capsys):
    # --gate 4 --set detector.name=planar had run planar at its own gate 9, saying nothing
    scan = tmp_path / "s.npz"
    assert cli.main(["scan", "--scene", "small", "--out", str(scan)]) == 0
    capsys.readouterr()
    code = cli.main(["-q", "detect", str(scan), *extra, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "out").exists()
