"""Real scans: detect_log, windows along a trajectory, repeatability on logs, the CLI.

The logs are written by the tests (``gradedge.io.write_carmen``) from a hand-made
plan: a room open on one side (no returns there) with a pillar, seen by a robot
driving along +x at 0.25 m per scan, so that the windows can be checked by hand.
"""

import json
import math

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments import cli
from gradedge.experiments.config import DetectorConfig, ExperimentConfig
from gradedge.experiments.pipeline.log_detection import EVENT_COLUMNS, detect_log
from gradedge.experiments.pipeline.summaries import log_summary as summary
from gradedge.experiments.pipeline.log_run import run_log_repeatability
from gradedge.experiments.scoring.metrics import COUNT_KEYS
from gradedge.experiments.run_config import RunConfig, load_run_config
from gradedge.experiments.sources.log_config import ReadOptions
from gradedge.experiments.sources.log_windows import choose_windows
from gradedge.experiments.scoring.metrics import score_metrics
from tests.helpers import ray_polygon


STEP = 0.25  # m of travel between consecutive scans of the test logs
ROOM = np.array([[-3.0, 8.0], [-3.0, -4.0], [14.0, -4.0], [14.0, 8.0]])  # open along the top edge: sky
PILLAR = np.array([[4.0, 2.0], [5.0, 2.0], [5.0, 3.0], [4.0, 3.0]])
GAMMA = math.pi / 180.0


def make_scans(count=44, *, step=STEP, seed=3):
    """Scans of ROOM and PILLAR from poses (k·step, 0, 0.1); ±1 cm noise, 1 cm readings."""
    rng = np.random.default_rng(seed)
    bearings = -math.pi / 2 + GAMMA * np.arange(181)
    scans = []
    for k in range(count):
        pose = (k * step, 0.0, 0.1)
        world = pose[2] + bearings
        r = np.minimum(ray_polygon(ROOM, pose[:2], world, closed=False), ray_polygon(PILLAR, pose[:2], world))
        r = np.where(np.isfinite(r), np.round(r + rng.normal(0.0, 0.01, r.size), 2), np.inf)
        scans.append(ge.Scan(ranges=r, variances=gio.DEFAULT_VARIANCE.variances(r), angle_min=-math.pi / 2,
                             angle_increment=GAMMA, range_min=0.0, range_max=50.0, pose=pose,
                             meta={"timestamp": float(k)}))
    return scans


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "room.log"
    gio.write_carmen(path, make_scans(), no_return_code=81.91)
    return path


@pytest.fixture(scope="module")
def small_run(log_path):
    return run_log_repeatability(log_path, ExperimentConfig(chance_draws=5), variants=True)


def _run_cli(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# -- windows ------------------------------------------------------------------------

def test_choose_windows_by_hand():
    x = np.column_stack([STEP * np.arange(44), np.zeros(44)])
    # chain: every 4th scan (1 m of travel); 11 chain scans -> two blocks of 5, scan 40 left over
    assert choose_windows(x, 1.0) == [(0, 4, 8, 12, 16), (20, 24, 28, 32, 36)]
    # sliding windows over the same chain
    assert choose_windows(x, 1.0, stride=1) == [tuple(range(4 * s, 4 * s + 17, 4)) for s in range(7)]
    assert choose_windows(x, 1.0, stride=1, max_windows=2) == [(0, 4, 8, 12, 16), (4, 8, 12, 16, 20)]
    # a stride longer than the window skips chain scans between windows
    assert choose_windows(x, 1.0, window=3, stride=4) == [(0, 4, 8), (16, 20, 24), (32, 36, 40)]
    assert choose_windows(x, 2.0, window=3) == [(0, 8, 16), (24, 32, 40)]
    assert choose_windows(x, 0.3, window=4)[0] == (0, 2, 4, 6)  # 0.5 m: the first scan >= 0.3 m on
    assert choose_windows(x, 20.0) == []


def test_choose_windows_counts_travel_not_displacement():
    # turning on the spot adds nothing; driving back and forth adds travel
    still = np.repeat([[0.0, 0.0], [1.0, 0.0]], 5, axis=0)
    assert choose_windows(still, 1.0, window=2) == [(0, 5)]
    there_and_back = np.array([[0, 0], [1, 0], [0, 0], [1, 0], [0, 0]], float)
    assert choose_windows(there_and_back, 1.0, window=5) == [(0, 1, 2, 3, 4)]
    with pytest.raises(ValueError, match="shape"):
        choose_windows(np.zeros(5), 1.0)
    with pytest.raises(ValueError, match="spacing"):
        choose_windows(still, -1.0)


def test_run_uses_the_windows_of_the_trajectory(small_run):
    m = small_run.metrics()
    assert m["windows"] == [[0, 4, 8, 12, 16], [20, 24, 28, 32, 36]] and m["n_windows"] == 2
    assert m["chain_scans"] == 11 and not m["stopped_early"]
    assert [small_run.travel[s.scan_id] for s in small_run.windows[1].scans] == pytest.approx([5.0, 6.0, 7.0, 8.0, 9.0])
    overlapping = run_log_repeatability(small_run.config.log, ExperimentConfig(chance_draws=2), stride=2,
                                        variants=False)
    assert overlapping.metrics()["windows"] == [[0, 4, 8, 12, 16], [8, 12, 16, 20, 24], [16, 20, 24, 28, 32],
                                                [24, 28, 32, 36, 40]]
    # the streaming run and choose_windows agree when the stride skips chain scans too
    sparse = run_log_repeatability(small_run.config.log, ExperimentConfig(chance_draws=2), window=3, stride=4,
                                   variants=False)
    positions = np.column_stack([STEP * np.arange(44), np.zeros(44)])
    assert sparse.metrics()["windows"] == [list(w) for w in choose_windows(positions, 1.0, window=3, stride=4)]


# -- metrics ----------------------------------------------------------------------------

def test_metrics_keys_are_the_simulated_ones_plus_spread(small_run):
    from gradedge.experiments.pipeline.scene_run import run_repeatability

    sim = run_repeatability(ExperimentConfig(scene="small", chance_draws=2)).metrics()
    real = small_run.metrics()
    sim_only = {"scene", "poses", "truth", "repeated_groups_at_true_discontinuities"}
    extra = {"source", "format", "windows_config", "windows", "chain_scans", "stopped_early",
             "features_per_scan", "spread", "read"}
    assert set(real) == (set(sim) - sim_only) | extra
    assert [set(r) for r in real["by_radius"]] == [set(sim["by_radius"][0]) | {"spread"}] * 4
    assert set(real["variants"]) == set(sim["variants"])
    # variants carry the plain counts and chance; the gain over free edges is the default's
    variant_row = set(real["variants"]["far_side"]["by_radius"][0])
    assert variant_row < set(real["by_radius"][0]) and not any("gain" in k for k in variant_row)
    assert set(real["spread"]) == set(COUNT_KEYS)
    assert set(real["spread"]["repeated_all"]) == {"mean", "std", "min", "max", "n"}
    json.dumps(real, allow_nan=False)


def test_metrics_are_means_over_windows(small_run):
    m = small_run.metrics()
    per = [score_metrics([w], 1.0) for w in small_run.windows]
    assert m["repeated_all"] == pytest.approx(np.mean([c["repeated_all"] for c in per]))
    assert m["chance_repeated_all"] == pytest.approx(np.mean([c["chance_repeated_all"] for c in per]))
    for row, radius in zip(m["by_radius"], small_run.experiment.radii):
        # the ratio of the means; per-window ratios only where that window's chance level is > 0
        chance = row["chance_repeated_all"]
        assert row["ratio_all"] == (None if chance == 0 else pytest.approx(row["repeated_all"] / chance))
        defined = [c for c in (score_metrics([w], radius) for w in small_run.windows)
                   if c["chance_repeated_all"] > 0]
        assert row["spread"]["ratio_all"]["n"] == len(defined)
    s = m["spread"]["repeated_all"]
    vals = [c["repeated_all"] for c in per]
    assert (s["min"], s["max"], s["n"]) == (min(vals), max(vals), 2)
    assert s["std"] == pytest.approx(np.std(vals, ddof=1))
    # the room's corners and the pillar are seen again from every scan of a window
    assert m["repeated_all"] > m["chance_repeated_all"]
    assert m["read"]["scans"] == 44 and m["read"]["no_return"] > 0
    assert m["noise"]["source"] == "estimated from the log"
    assert m["noise"]["model"] == gio.VarianceModel.constant(m["noise"]["sigma_estimated"]).to_dict()
    assert sum(m["features_per_pose"]) > 0
    assert "all 5 scans" in summary(m)


def test_scans_without_poses_and_short_logs_are_errors(tmp_path):
    raw = tmp_path / "raw.log"
    gio.write_carmen(raw, make_scans(6), record="RAWLASER1", vertices=False)
    with pytest.raises(ValueError, match="no pose"):
        run_log_repeatability(raw)
    short = tmp_path / "short.log"
    gio.write_carmen(short, make_scans(6))
    with pytest.raises(ValueError, match="no window of 5 scans"):
        run_log_repeatability(short)


def test_lenient_counting_is_surfaced(tmp_path, log_path, capsys):
    lines = log_path.read_text().splitlines()
    lines.insert(7, "NOT_A_RECORD 1 2 3")
    bad = tmp_path / "bad.log"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(gio.LogError, match=":8:"):
        run_log_repeatability(bad, ExperimentConfig(chance_draws=2), variants=False)
    res = run_log_repeatability(bad, ExperimentConfig(chance_draws=2), ReadOptions(lenient=True), variants=False)
    m = res.metrics()
    assert m["read"]["skipped"] == 1 and ":8:" in m["read"]["skipped_lines"][0]
    assert "1 bad lines skipped (lenient)" in summary(m)
    code, _, err = _run_cli(["repeatability", "--log", str(bad), "--quiet", "--out", str(tmp_path)], capsys)
    assert code == 2 and err.count("\n") == 1 and ":8:" in err


# -- detect_log ----------------------------------------------------------------------

def test_detect_log_events_table(log_path):
    det = detect_log(log_path, DetectorConfig(), ReadOptions(range_sigma="0.02"), max_scans=3)
    assert det.scans == det.posed_scans == 3 and set(det.events) == set(EVENT_COLUMNS)
    scans = gio.read_scans(log_path, variance=gio.VarianceModel.constant(0.02)).scans[:3]
    for k, scan in enumerate(scans):
        events = ge.detect_scan(scan, **DetectorConfig().kwargs()).events
        rows = det.events["scan"] == k
        assert det.events["index"][rows].tolist() == [e.index for e in events]
        assert det.events["kind"][rows].tolist() == [e.kind for e in events]
        near = [e.near_index for e in events]
        np.testing.assert_allclose(np.column_stack([det.events["x_m"][rows], det.events["y_m"][rows]]),
                                   scan.points()[near])
    assert {"gap", "gradient"} <= set(det.events["kind"].tolist())  # the open side: sky to the left
    m = det.metrics()
    assert m["noise"]["model"]["sigma0_m"] == 0.02 and m["noise"]["source"] == "given" and m["events"] == len(det) and m["read"]["scans"] == 3


# -- CLI ----------------------------------------------------------------------------

def test_cli_detect_log(log_path, tmp_path, capsys):
    code, out, err = _run_cli(["detect", str(log_path), "--out", str(tmp_path), "--quiet",
                               "--range-sigma", "0.01+0.001r"], capsys)
    assert code == 0, err
    run = tmp_path / "latest"
    header = (run / "events.csv").read_text().splitlines()[0]
    assert header == ",".join(EVENT_COLUMNS)
    m = json.loads((run / "metrics.json").read_text())
    assert m["scans"] == 44 and m["noise"]["model"]["kind"] == "linear" and m["read"]["skipped"] == 0
    assert "44 scans (44 with poses)" in out and "sigma = 0.01 m + 0.001 * r" in out
    # its config.toml is the whole of what ran: the log by its absolute path, and a scan limit
    import tomllib

    code, out, err = _run_cli(["detect", str(log_path), "--max-scans", "3", "--out", str(tmp_path / "lim"),
                               "--quiet"], capsys)
    assert code == 0 and "3 scans" in out, err
    log = tomllib.loads((tmp_path / "lim" / "latest" / "config.toml").read_text())["log"]
    assert log["path"] == str(log_path.resolve()) and log["max_scans"] == 3
    # log-only options on a .npz scan are refused in one line
    code, _, err = _run_cli(["detect", str(tmp_path / "scan.npz"), "--lenient"], capsys)
    assert code == 2 and "only apply to logs" in err


def test_cli_repeatability_log_is_deterministic(log_path, tmp_path, capsys):
    argv = ["repeatability", "--log", str(log_path), "--quiet", "--seed", "3"]
    code, out, err = _run_cli(argv + ["--out", str(tmp_path / "a")], capsys)
    assert code == 0, err
    assert out.index("repeatability per feature (2 windows") < out.index("all 5 scans: gain")
    assert "2 windows of 5 scans" in out and "≥ 2" not in out
    code, _, err = _run_cli(argv + ["--out", str(tmp_path / "b"), "--no-figures"], capsys)
    assert code == 0, err
    a, b = tmp_path / "a" / "latest", tmp_path / "b" / "latest"
    for name in ("config.toml", "metrics.json", "run.json", "features.csv", "windows.csv", "windows.png"):
        assert (a / name).is_file(), name
    assert (a / "metrics.json").read_bytes() == (b / "metrics.json").read_bytes()
    assert (a / "features.csv").read_bytes() == (b / "features.csv").read_bytes()
    # the saved config holds the log options and reproduces the run
    again = load_run_config(a / "config.toml")
    assert isinstance(again, RunConfig) and again.kind == "log" and again.log == str(log_path) and again.experiment.seed == 3
    assert again.read == ReadOptions() and again.windows.spacing == 1.0 and again.windows.stride == 5
    code, _, err = _run_cli(["repeatability", "--log", str(log_path), "--config", str(a / "config.toml"), "--quiet",
                             "--no-figures", "--out", str(tmp_path / "c")], capsys)
    assert code == 0, err
    assert (tmp_path / "c" / "latest" / "metrics.json").read_bytes() == (a / "metrics.json").read_bytes()


def test_cli_repeatability_log_figure_format(log_path, tmp_path, capsys):
    code, _, err = _run_cli(["repeatability", "--log", str(log_path), "--quiet", "--format", "svg", "--out",
                             str(tmp_path)], capsys)
    assert code == 0, err
    run = tmp_path / "latest"
    assert (run / "windows.svg").read_bytes().startswith(b"<?xml") and not (run / "windows.png").exists()
    code, _, err = _run_cli(["repeatability", "--log", str(log_path), "--quiet", "--dpi", "2000", "--out",
                             str(tmp_path / "x")], capsys)
    assert code == 2 and "figure dpi: expected 50 to 1200, got 2000" in err


def test_cli_log_option_errors(log_path, tmp_path, capsys, monkeypatch):
    code, _, err = _run_cli(["repeatability", "--log", str(log_path), "--scene", "small"], capsys)
    assert code == 2 and "exclude each other" in err
    code, _, err = _run_cli(["repeatability", "--scene", "small", "--spacing", "2"], capsys)
    assert code == 2 and "--spacing only apply to real logs" in err
    code, _, err = _run_cli(["repeatability", "--log", str(log_path), "--spacing", "9", "--quiet",
                             "--out", str(tmp_path)], capsys)
    assert code == 2 and "no window" in err and err.count("\n") == 1
    code, _, err = _run_cli(["detect", str(log_path), "--range-sigma", "abc", "--out", str(tmp_path)], capsys)
    assert code == 2 and "bad variance model" in err

    import gradedge.io.bag_access as access

    def missing():
        raise ImportError("reading ROS bags needs the optional 'rosbags' package: pip install 'gradedge[ros]'")

    monkeypatch.setattr(access, "rosbags_api", missing)
    code, _, err = _run_cli(["detect", str(tmp_path / "x.bag"), "--quiet", "--out", str(tmp_path)], capsys)
    assert code == 2 and err.count("\n") == 1 and "rosbags" in err


def test_cli_repeatability_on_fr079(fr079, tmp_path, capsys):
    code, out, err = _run_cli(["repeatability", "--log", str(fr079), "--max-windows", "3",
                               "--no-figures", "--quiet", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    m = json.loads((tmp_path / "latest" / "metrics.json").read_text())
    assert m["n_windows"] == 3 and m["stopped_early"] and m["read"]["format"] == "carmen"
    assert m["windows"][0][0] == 0 and all(len(w) == 5 for w in m["windows"])
    assert m["variants"] == {} and m["read"]["poses"] == {"VERTEX2": m["read"]["scans"]}
    assert "3 windows of 5 scans" in out


def test_cli_detect_bag_and_repeatability_needs_poses(tmp_path, capsys):
    pytest.importorskip("rosbags")
    bag = tmp_path / "room.bag"
    gio.write_rosbag(bag, make_scans(3), topic="/scan")
    code, out, err = _run_cli(["detect", str(bag), "--topic", "/scan", "--quiet", "--out", str(tmp_path / "r")],
                              capsys)
    assert code == 0, err
    m = json.loads((tmp_path / "r" / "latest" / "metrics.json").read_text())
    assert m["scans"] == 3 and m["posed_scans"] == 0 and m["read"]["format"] == "rosbag1"
    rows = (tmp_path / "r" / "latest" / "events.csv").read_text().splitlines()[1:]
    assert rows and all(r.endswith(",,") for r in rows)  # no pose: no world x, y
    code, _, err = _run_cli(["repeatability", "--log", str(bag), "--quiet", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "no pose" in err


def test_cli_detect_memory_does_not_grow_with_the_log(fr079, tmp_path, capsys):
    # events.csv is written as the scans are detected: the peak of 500 scans is that
    # of 50 (kept, the table took ~22 kB a scan of this log: 10 MB more, ten times the
    # bound; tracemalloc slows the run several times over, so no longer a log than that)
    import tracemalloc

    peaks = {}
    for n in (50, 500):
        argv = ["detect", str(fr079), "--quiet", "--range-sigma", "0.01", "--max-scans", str(n),
                "--out", str(tmp_path / f"out{n}")]
        tracemalloc.start()
        try:
            assert cli.main(argv) == 0, capsys.readouterr().err
            peaks[n] = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
    m = json.loads((tmp_path / "out500" / "latest" / "metrics.json").read_text())
    assert m["scans"] == 500 and m["events"] > 500 * 20
    rows = (tmp_path / "out500" / "latest" / "events.csv").read_text().splitlines()
    assert len(rows) == m["events"] + 1
    assert peaks[500] - peaks[50] < 1_000_000, peaks


def test_detect_log_streamed_and_kept_write_the_same_events(log_path, tmp_path):
    from gradedge.experiments.pipeline.log_detection import write_log_detection

    read = ReadOptions(range_sigma="0.02")
    (tmp_path / "kept").mkdir()
    (tmp_path / "streamed").mkdir()
    kept = detect_log(log_path, DetectorConfig(), read)
    streamed = detect_log(log_path, DetectorConfig(), read, events_csv=tmp_path / "streamed" / "events.csv")
    assert streamed.events is None and len(streamed) == len(kept) > 0
    assert write_log_detection(kept, tmp_path / "kept") == write_log_detection(streamed, tmp_path / "streamed")
    for name in ("events.csv", "metrics.json"):
        assert (tmp_path / "kept" / name).read_bytes() == (tmp_path / "streamed" / name).read_bytes()
    with pytest.raises(ValueError, match="streamed to"):
        write_log_detection(streamed, tmp_path / "kept")


def test_a_log_without_a_window_names_its_cause_and_the_fix_that_fits(tmp_path):
    import dataclasses

    from gradedge.experiments.sources.log_windows import no_window_reason
    from gradedge.experiments.sources.log_config import WindowConfig
    from gradedge.io.base import ReadStats

    still = tmp_path / "still.log"
    gio.write_carmen(still, make_scans(12, step=0.0))
    with pytest.raises(ValueError, match="the poses never move") as err:
        run_log_repeatability(still)
    assert "--spacing" not in str(err.value)  # lowering the spacing would not help
    cfg = WindowConfig()
    stats = ReadStats(source="b.bag", format="rosbag2")
    stats.ignored["/odom (base_link): pose at a repeated stamp"] = 299
    msg = no_window_reason("b.bag", 300, 0.0, cfg, stats)
    assert "stamps repeat" in msg and "299 poses" in msg and "--spacing" not in msg
    stats = dataclasses.replace(ReadStats(source="b.bag", format="rosbag2"), dropped=40)
    assert "40 scans fell outside the poses' time range" in no_window_reason("b.bag", 2, 0.5, cfg, stats)
    assert "lower --spacing" in no_window_reason("x.log", 6, 1.2, cfg, ReadStats(source="x.log", format="carmen"))


def test_the_papers_windows_scored_beside_the_protocol_give_the_sequential_numbers(log_path, monkeypatch):
    """A log run scores each window's paper counts in a second thread while the protocol
    scores the same window (pipeline.experiment._score_log_windows); one thread
    (GRADEDGE_THREADS=1) scores them one after the other: the same numbers."""
    import json
    import threading

    from gradedge.experiments.pipeline.log_run import LogScorer
    from gradedge.experiments.results import json_ready

    def metrics():
        return json.dumps(json_ready(run_log_repeatability(log_path, ExperimentConfig(chance_draws=5)).metrics()))

    where = []  # the thread each paper window was scored in
    real = LogScorer.add

    def spy(self, window):
        where.append(threading.current_thread().name)
        return real(self, window)

    monkeypatch.setattr(LogScorer, "add", spy)
    monkeypatch.setenv("GRADEDGE_THREADS", "2")
    side_by_side = metrics()
    beside, where[:] = set(where), []
    monkeypatch.setenv("GRADEDGE_THREADS", "1")
    assert side_by_side == metrics()
    assert beside and all(name.startswith("gradedge-paper") for name in beside) and set(where) == {"MainThread"}
