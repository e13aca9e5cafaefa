"""Reader hardening (issue 14): every reader error is located, lenient mode skips what
is one record's fault, junk stays small, BOMs and truncated files are handled, noise
flags are bounded.  Each case was reproduced on the code before the fix."""

import gzip
import io
import json

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments import cli
from gradedge.experiments.config import ConfigError
from gradedge.experiments.sources.log_config import ReadOptions
from tests.integration.test_real import make_scans


def _log(tmp_path, name="room.log", count=12):
    path = tmp_path / name
    gio.write_carmen(path, make_scans(count), no_return_code=81.91)
    return path


def _cli(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _coarse_line(scan):
    """A ROBOTLASER1 line for ``scan`` with a 0.6 rad increment (> π/6)."""
    import dataclasses

    buf = io.StringIO()
    gio.write_carmen(buf, [dataclasses.replace(scan, angle_increment=0.6)], vertices=False)
    return buf.getvalue()


# -- a coarse scan is one record's fault ----------------------------------------------

def test_coarse_angle_increment_is_located_and_skipped_when_lenient(tmp_path, capsys):
    path = _log(tmp_path)
    lines = path.read_text().splitlines(True)
    laser_lines = [i for i, line in enumerate(lines) if line.startswith("ROBOTLASER1")]
    lines[laser_lines[5]] = _coarse_line(make_scans(6)[5])
    path.write_text("".join(lines))
    with pytest.raises(gio.LogError) as err:
        gio.read_scans(path)
    assert err.value.line == laser_lines[5] + 1 and err.value.field == "angular_resolution"
    assert f"{path}:{laser_lines[5] + 1}: ROBOTLASER1 field 'angular_resolution'" in str(err.value)
    log = gio.read_scans(path, lenient=True)
    assert len(log) == 11 and log.stats.skipped == 1 and log.stats.poses == {"VERTEX2": 11}
    code, out, err_text = _cli(["detect", str(path), "--lenient", "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 0 and "11 scans" in out and "1 bad lines skipped (lenient)" in out, err_text
    code, _, err_text = _cli(["detect", str(path), "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and f"{path}:{laser_lines[5] + 1}:" in err_text and "π/6" in err_text


def test_flaser_with_too_few_readings_names_the_guess(tmp_path):
    path = tmp_path / "f.log"
    path.write_text("FLASER 3 1 2 3 0 0 0 0 0 0 1 h 1\n")
    with pytest.raises(gio.LogError, match=r"f\.log:1: FLASER field 'num_readings': .*guess for 3 readings is 1\.57"):
        gio.read_scans(path)


def test_bag_coarse_increment_is_located(tmp_path):
    pytest.importorskip("rosbags")
    from tests.bags import BagWriter, laserscan

    path = tmp_path / "coarse.bag"
    with BagWriter(path, 1) as w:
        for k, inc in enumerate([0.01, 0.6, -0.6, 0.01]):
            w.add("/scan", gio.LASERSCAN, 0.1 * k, laserscan(w.store, 0.1 * k, np.ones(5), angle_increment=inc))
    with pytest.raises(gio.LogError) as err:
        gio.read_scans(path)
    assert err.value.line == 2 and err.value.field == "angle_increment" and f"{path}:2: /scan" in str(err.value)
    log = gio.read_scans(path, lenient=True)
    assert len(log) == 2 and log.stats.skipped == 2


def test_an_origin_that_overflows_is_the_records_fault(tmp_path):
    from tests.unit.gradedge.test_io import robotlaser

    good = robotlaser(3, ["1.0", "2.0", "3.0"]).replace(" 3.141720 0.008727 ", " 0.02 0.01 ")
    huge = robotlaser(3, ["1.0", "2.0", "3.0"], pose=(-1e308, 0.0, 0.0), laser=(1e308, 0.0, 0.0))
    huge = huge.replace(" 3.141720 0.008727 ", " 0.02 0.01 ")
    path = tmp_path / "o.log"
    path.write_text(f"{good}\n{huge}\n{good}\n")
    with pytest.raises(gio.LogError, match=r"o\.log:2: ROBOTLASER1: origin must be 3 finite numbers"):
        gio.read_scans(path)
    assert len(gio.read_scans(path, lenient=True)) == 2


# -- junk stays small ------------------------------------------------------------------

def test_junk_lines_make_short_messages_and_a_small_metrics_json(tmp_path, capsys):
    path = _log(tmp_path, count=6)
    with open(path, "a") as fh:
        for k in range(20):
            fh.write(("X" if k % 2 else "ROBOTLASER1 0 ") * 50_000 + "\n")  # 0.5-0.7 MB each
    with pytest.raises(gio.LogError) as err:
        gio.read_scans(path)
    assert len(str(err.value)) < 1200
    log = gio.read_scans(path, lenient=True)
    assert log.stats.skipped == 20 and all(len(m) <= gio.MAX_SKIPPED_CHARS + 1 for m in log.stats.skipped_lines)
    assert str(path) in log.stats.skipped_lines[0]  # still says where
    out = tmp_path / "r"
    code, stdout, _ = _cli(["detect", str(path), "--lenient", "--quiet", "--out", str(out)], capsys)
    assert code == 0 and "20 bad lines skipped" in stdout
    assert (out / "latest" / "metrics.json").stat().st_size < 30_000


def test_long_junk_tokens_are_cut_in_messages():
    err = gio.LogError("f.log", 3, "not a number: " + "9" * 100_000, record="Y" * 10_000, field="range[0]")
    assert len(str(err)) < 1200 and str(err).startswith("f.log:3: YYYY") and "chars]" in str(err)


# -- byte order mark -----------------------------------------------------------------

@pytest.mark.parametrize("how", ["file", "gz", "stream"])
def test_a_utf8_bom_is_accepted(tmp_path, how):
    text = _log(tmp_path).read_text()
    data = "\ufeff" + text
    if how == "file":
        source = tmp_path / "bom.log"
        source.write_text(data, encoding="utf-8")
    elif how == "gz":
        source = tmp_path / "bom.log.gz"
        source.write_bytes(gzip.compress(data.encode("utf-8")))
    else:
        source = io.StringIO(data)
    log = gio.read_carmen(source)  # strict: the first VERTEX2 is no unknown record
    assert len(log) == 12 and log.stats.poses == {"VERTEX2": 12} and log.stats.skipped == 0


# -- truncated files ------------------------------------------------------------------

def test_truncated_gz_is_one_located_error_and_lenient_keeps_what_was_read(tmp_path, capsys):
    text = _log(tmp_path, count=24).read_text()
    whole = gzip.compress(text.encode())
    path = tmp_path / "cut.log.gz"
    path.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(gio.LogError) as err:
        gio.read_scans(path)
    line = err.value.line
    assert line > 1 and f"{path}:{line}: truncated or corrupt compressed file" in str(err.value)
    assert f"after {line - 1} complete lines" in str(err.value)
    log = gio.read_scans(path, lenient=True)
    assert log.stats.truncated and 0 < len(log) < 24 and any("truncated" in m for m in log.stats.skipped_lines)
    # what was kept is what the whole file gives for those scans
    full = gio.read_carmen(io.StringIO(text))
    assert all(np.array_equal(a.ranges, b.ranges) and a.pose == b.pose for a, b in zip(log, full))
    code, _, err_text = _cli(["detect", str(path), "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and err_text.count("\n") == 1 and f"{path}:{line}:" in err_text
    code, out, _ = _cli(["detect", str(path), "--lenient", "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 0 and "file truncated" in out
    metrics = json.loads((tmp_path / "r" / "latest" / "metrics.json").read_text())
    assert metrics["read"]["truncated"] is True


def test_not_a_gzip_file_is_a_located_error(tmp_path):
    path = tmp_path / "fake.log.gz"
    path.write_bytes(b"VERTEX2 0 0 0 0\n")
    with pytest.raises(gio.LogError, match=r"fake\.log\.gz:1: truncated or corrupt compressed file: BadGzipFile"):
        gio.read_scans(path)


def test_truncated_npz_scan_is_one_clear_error(tmp_path, capsys):
    from gradedge.experiments.sources.scanfile import ScanFileError, load_scan, save_scan

    scan = make_scans(1)[0]
    path = save_scan(scan, tmp_path / "s.npz")
    data = path.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ScanFileError, match=r"cut\.npz: truncated or corrupt \.npz scan file"):
        load_scan(cut)
    code, _, err = _cli(["detect", str(cut), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "cut.npz: truncated or corrupt" in err and "internal error" not in err
    assert len(load_scan(path)) == len(scan)


# -- noise flags ------------------------------------------------------------------------

@pytest.mark.parametrize("text", ["1e-200", "1e300", "5e-7", "11", "0.01+2r", "0+1e-9r"])
def test_range_sigma_out_of_the_sensible_range_is_refused(tmp_path, capsys, text):
    with pytest.raises(ValueError, match="outside the sensible range"):
        gio.VarianceModel.parse(text)
    with pytest.raises(ConfigError, match=r"\[log\]: range_sigma: .*outside the sensible range"):
        ReadOptions(range_sigma=text)
    path = _log(tmp_path, count=6)
    code, out, err = _cli(["detect", str(path), "--range-sigma", text, "--quiet", "--out", str(tmp_path / "r")],
                          capsys)
    assert code == 2 and err.startswith(f"gradedge: error: --range-sigma {text!r}: ") and not out
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_range_sigma_bounds_themselves_are_accepted():
    for text in ("1e-6", "10", "0+1r", "0.01+1e-6r"):
        assert gio.VarianceModel.parse(text).check_sensible()
    assert ReadOptions(range_sigma=1e-6).range_sigma.sigma0 == 1e-6
    with pytest.raises(ConfigError, match="range_sigma"):
        ReadOptions(range_sigma=1e300)
    # the library class itself stays permissive (an estimate may be finer than a user would state)
    assert gio.VarianceModel.constant(1e-9).sigma0 == 1e-9


@pytest.mark.parametrize("value", ["", ",", " , "])
def test_compare_with_no_detector_named_is_an_error(tmp_path, capsys, value):
    code, out, err = _cli(["compare", "--scene", "small", "--detectors", value, "--quiet", "--out",
                           str(tmp_path / "r")], capsys)
    assert code == 2 and "--detectors" in err and "names no detector" in err and not out


def test_auto_noise_on_a_tiny_log_names_the_file_and_the_way_out(tmp_path, capsys):
    path = tmp_path / "tiny.log"
    gio.write_carmen(path, make_scans(1), no_return_code=81.91)
    with pytest.raises(gio.LogError, match=r"tiny\.log: cannot estimate the range noise .*too little data.*"
                                           r"--range-sigma SIGMA"):
        ReadOptions().resolve(path)
    code, _, err = _cli(["detect", str(path), "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "tiny.log: cannot estimate" in err
    code, _, _ = _cli(["detect", str(path), "--quiet", "--range-sigma", "0.01", "--out", str(tmp_path / "r")], capsys)
    assert code == 0


# --------------------------------------------------------------------------- files that are not files


def test_a_device_or_folder_is_refused_before_a_byte_is_read(tmp_path):
    import gradedge.scenes as scenes
    from gradedge.experiments.config import ConfigError, read_toml
    from gradedge.io.base import read_small_file

    for path, what in (("/dev/zero", "character device"), (tmp_path, "folder")):
        with pytest.raises(gio.LogError, match=what) as err:
            list(gio.open_scans(str(path)))
        assert str(path) in str(err.value)
        with pytest.raises(ConfigError, match=what):
            read_toml(path)
        with pytest.raises(OSError, match=what):
            read_small_file(path)
    with pytest.raises(scenes.SceneError, match="character device"):
        scenes.load("/dev/zero")


def test_a_file_without_line_breaks_is_one_error_at_line_1_not_a_full_read(tmp_path):
    from gradedge.io.base import MAX_LINE_CHARS

    path = tmp_path / "zeros.log"
    path.write_bytes(b"\0" * (MAX_LINE_CHARS + 10))
    with pytest.raises(gio.LogError, match="longer than") as err:
        list(gio.open_scans(path))
    assert err.value.line == 1
    # a long line that does end is read as a line (a junk record, skipped when lenient)
    path.write_text("X" * 1000 + "\n" + "Y" * (MAX_LINE_CHARS - 1) + "\n")
    reader = gio.open_scans(path, lenient=True)
    with pytest.raises(gio.LogError, match="no scans|no laser|scan"):
        list(reader)


def test_an_oversized_config_is_refused_unread(tmp_path):
    from gradedge.experiments.config import ConfigError, read_toml
    from gradedge.io.base import MAX_TEXT_FILE_BYTES

    path = tmp_path / "big.toml"
    with open(path, "wb") as fh:
        fh.truncate(MAX_TEXT_FILE_BYTES + 1)  # sparse: no disk used
    with pytest.raises(ConfigError, match="larger than"):
        read_toml(path)


def test_a_scene_through_a_symlink_finds_its_meshes_beside_the_real_file(tmp_path):
    import shutil

    import gradedge.scenes as scenes

    real = tmp_path / "real"
    real.mkdir()
    src = scenes.scene_path("mesh_example")
    shutil.copy(src, real / "scene.toml")
    shutil.copytree(src.parent / "assets", real / "assets")
    elsewhere = tmp_path / "links"
    elsewhere.mkdir()
    (elsewhere / "scene.toml").symlink_to(real / "scene.toml")
    scene = scenes.load(elsewhere / "scene.toml")
    assert scene.name == scenes.load(real / "scene.toml").name
    assert len(scene.objects) == len(scenes.load("mesh_example").objects)


def test_a_folder_that_is_no_ros2_bag_says_so(tmp_path):
    # the README takes a ROS 2 bag's folder as a log: a folder without its metadata.yaml
    # once got only "is a folder, not a file"
    import gradedge.io as gio

    with pytest.raises(gio.LogError, match=r"is a folder, not a file \(nor a ROS 2 bag: it holds no metadata.yaml\)"):
        list(gio.open_scans(tmp_path))


def test_bytes_for_a_path_or_for_lines_are_refused_naming_what_to_do(tmp_path):
    # a bytes path was iterated as "lines" of ints (AttributeError), bytes lines failed in startswith
    path = tmp_path / "x.log"
    path.write_text("x\n", encoding="utf-8")
    with pytest.raises(TypeError, match=r"source must be a path \(str or os.PathLike of str\) or lines of str, got bytes"):
        gio.read_carmen(bytes(path))
    with pytest.raises(TypeError, match=r"line 1 of the lines given is bytes, not str: decode the lines first"):
        gio.read_carmen([b"x\n"])
    for bad in (bytes(path), [b"x\n"]):
        with pytest.raises(TypeError, match=r"path must be a file path \(str or os.PathLike of str\)"):
            gio.open_scans(bad)
    with open(path, "rb") as fh, pytest.raises(TypeError, match=r"reads bytes, not str: open it in text mode"):
        gio.read_carmen(fh)


def test_a_lenient_cut_takes_only_what_it_explains(tmp_path):
    # the cut explains one VERTEX2 without its scan (or one scan without its VERTEX2), no more
    lines = (tmp_path / "full.log")
    import gradedge as ge

    scans = [ge.Scan(np.full(10, 3.0), np.full(10, 1e-4), 0.0, 0.01, range_max=50.0, pose=(k, 0.0, 0.0))
             for k in range(2)]
    gio.write_carmen(lines, scans)
    text = lines.read_text(encoding="utf-8")
    extra = "".join(f"VERTEX2 {k} {k}.0 0.0 0.0\n" for k in range(2, 5))  # 5 VERTEX2 for 2 scans
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(gzip.compress((text + extra).encode())[:-12])
    reader = gio.open_scans(cut, lenient=True)
    list(reader)
    assert reader.stats.truncated and any("VERTEX2 records for" in m for m in reader.stats.skipped_lines)


def test_a_cut_gz_of_a_posed_log_skips_only_the_cut(tmp_path, fr079):
    # the VERTEX2 of the scan the cut took was counted as one VERTEX2 too many, after the cut
    data = gzip.compress(fr079.read_bytes(), compresslevel=1)  # a gz like any other, in 0.02 s (level 9: 0.55 s)
    path = tmp_path / "cut.log.gz"
    path.write_bytes(data[: len(data) // 3])
    reader = gio.open_scans(path, lenient=True)
    scans = list(reader)
    stats = reader.stats
    assert stats.truncated and stats.skipped == 1 and len(scans) > 100
    assert "truncated or corrupt compressed file" in stats.skipped_lines[-1]
    with pytest.raises(gio.LogError, match="truncated or corrupt compressed file"):
        list(gio.open_scans(path))
