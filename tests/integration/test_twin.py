"""The twin of a log (``gradedge twin``): a synthetic log of a known room, where the walls
and the range noise are known, the command end to end, bad input, and the shared log.

The room is tests/integration/test_real.py's (``make_scans``): a 17 x 12 m room open
along its top edge, a 1 m pillar, 44 scans driving along +x, ranges with σ = 1 cm
written to the cm.
"""

import json
import math

import numpy as np
import pytest

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments import cli
from gradedge.experiments.pipeline.run import ProtocolSettings
from gradedge.experiments.twin import fit, gap
from gradedge.experiments.twin.build import build_twin
from gradedge.experiments.twin.logscans import read_log
from gradedge.experiments.twin.map import build_map
from tests.integration.test_real import PILLAR, ROOM, make_scans

SIGMA = 0.01  # make_scans' range noise (m)


def _segments():
    room = [(ROOM[i], ROOM[i + 1]) for i in range(len(ROOM) - 1)]  # open along the top edge
    pillar = [(PILLAR[i], PILLAR[(i + 1) % len(PILLAR)]) for i in range(len(PILLAR))]
    return room + pillar


def _distance_to_walls(p):
    """(m,) distance of points ``p`` ((m, 2)) to the nearest true wall segment (m)."""
    best = np.full(len(p), np.inf)
    for a, b in _segments():
        a, b = np.asarray(a, float), np.asarray(b, float)
        t = np.clip(((p - a) @ (b - a)) / np.dot(b - a, b - a), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1))
    return best


@pytest.fixture(scope="module")
def room_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("twin") / "room.log"
    gio.write_carmen(path, make_scans(), no_return_code=81.91)
    return path


@pytest.fixture(scope="module")
def room_twin(room_log, tmp_path_factory):
    return build_twin(room_log, tmp_path_factory.mktemp("scene"))


def test_the_twin_recovers_the_rooms_walls_within_2_cm(room_twin):
    w = room_twin.walls
    centres = w.segments.mean(axis=1)
    d = _distance_to_walls(centres)
    assert len(w) > 500
    # each quad within 2 cm of a true wall, bar a few grazing ones seen by three returns (σ 1 cm)
    assert np.percentile(d, 99) <= 0.02 and d.max() <= 0.03, np.sort(d)[-5:]
    assert np.median(d) <= 0.005
    # each true wall: the quads on it lie on its line, on average within 5 mm
    for a, b in _segments():
        a, b = np.asarray(a, float), np.asarray(b, float)
        u = (b - a) / np.linalg.norm(b - a)
        along = (centres - a) @ u
        off = (centres - a) @ np.array([-u[1], u[0]])
        on = (np.abs(off) < 0.05) & (along > 0) & (along < np.linalg.norm(b - a))
        if on.sum() >= 20:
            assert abs(off[on].mean()) <= 0.005 and np.percentile(np.abs(off[on]), 95) <= 0.02
    # every wall is mapped: samples along each true wall the scans see have a quad centre near them
    for a, b in _segments()[2:3]:  # the room's far (right) wall, in front of every pose
        s = np.asarray(a) + np.linspace(0.05, 0.95, 40)[:, None] * (np.asarray(b) - np.asarray(a))
        near = np.min(np.linalg.norm(s[:, None, :] - centres[None, :, :], axis=2), axis=1)
        assert near.max() <= 0.05


def test_the_twin_recovers_sigma_within_10_percent(room_twin):
    noise = room_twin.noise
    assert noise.quantum == 0.01
    for r in (3.0, 6.0, 10.0):
        assert abs(float(noise.sensor_sigma(r)) - SIGMA) <= 0.1 * SIGMA, (r, noise.to_dict())
    # against the map the residuals spread as the readings do (σ and the cm quantum), plus the map's own
    s = float(noise.residual(5.0))
    assert math.hypot(SIGMA, 0.01 / math.sqrt(12)) * 0.9 <= s <= 0.02


def test_the_twins_ranges_match_the_held_out_scans(room_twin):
    r = room_twin.report
    # a static room: the twin's residual is the noise of two scans (sim and real) and the cm quantum
    assert r["range_residual_median_m"] <= 0.015
    assert r["hit_agreement"] >= 0.98
    assert r["dynamic_beams"]["share_of_returns"] <= 0.005  # a static room: a pillar corner at most
    assert r["plane_residuals"]["ks_statistic"] <= 0.1
    assert 0.0 <= r["dropout_auc"] <= 1.0


def test_the_twin_sees_a_wall_the_map_has_not_as_dynamic(room_log, tmp_path):
    # a person in front of the right wall in the held-out scans only: reported apart, not in the map
    scans = make_scans()
    for k in range(1, len(scans), 2):
        r = scans[k].ranges.copy()
        r[100:106] = np.minimum(r[100:106], 1.5)
        scans[k] = type(scans[k])(ranges=r, variances=scans[k].variances, angle_min=scans[k].angle_min,
                                  angle_increment=scans[k].angle_increment, range_min=0.0, range_max=50.0,
                                  pose=scans[k].pose, meta=scans[k].meta)
    path = tmp_path / "person.log"
    gio.write_carmen(path, scans, no_return_code=81.91)
    t = build_twin(path, tmp_path)
    d = t.report["dynamic_beams"]
    assert d["beams"] >= 6 * 20 and d["scans_with_any"] >= 20
    # the person stands where the even scans' beams pass: seen through, unlike the walls
    seen = d["seen_through_by_the_build_half"]
    assert seen["dynamic_returns"] > 0.9 and seen["other_returns"] < 0.2, seen
    # the static floor leaves exactly the dynamic beams out of the rendered one
    rendered = t.report["floor"]["rendered"]
    assert rendered["static"]["real_vs_real"]["beams"] < rendered["real_vs_real"]["beams"]
    assert rendered["static"]["twin_on_same_beams"]["beams"] == rendered["static"]["real_vs_real"]["beams"]
    left_out = sum(int((t.dynamic[i] & np.isfinite(rr) & np.isfinite(t.test.ranges[i]) & np.isfinite(t.test_sim[i])).sum())
                   for i, _, _, rr, _ in t.rendered)
    assert rendered["real_vs_real"]["beams"] - rendered["static"]["real_vs_real"]["beams"] == left_out > 0
    # the twin's residual without the person is the static world's: small, as on the room alone
    assert t.report["range_gap"]["static"]["p90_m"] < 0.1 < d["residual"]["median_m"]
    # the features at the person's edges are left out of the rates away from dynamic beams
    from gradedge.experiments.twin import detectors

    rows = detectors.feature_gap(t.test, t.test.ranges, t.test_sim, names=("range_jump",), dynamic=t.dynamic)
    away = rows["range_jump"]["away_from_dynamic"]
    assert away["real_features_left_out"] > 0
    assert away["match_rate_real_in_sim"] > rows["range_jump"]["match_rate_real_in_sim"]


def test_erroneous_readings_are_neither_returns_nor_no_returns(room_log, tmp_path):
    # NaN readings (REP 117 "erroneous") were counted as no-returns, and by the reader as nothing
    scans = make_scans()
    nan = 0
    for k in range(1, len(scans), 2):
        r = scans[k].ranges.copy()
        r[::20] = np.nan
        nan += int(np.isnan(r).sum())
        scans[k] = type(scans[k])(ranges=r, variances=scans[k].variances, angle_min=scans[k].angle_min,
                                  angle_increment=scans[k].angle_increment, range_min=0.0, range_max=50.0,
                                  pose=scans[k].pose, meta=scans[k].meta)
    path = tmp_path / "nan.log"
    gio.write_carmen(path, scans, no_return_code=81.91)
    assert gio.read_carmen(path).stats.erroneous == nan
    t = build_twin(path, tmp_path)
    ret, real = t.report["returns"], t.test.ranges
    assert ret["beams"] == real.size - nan
    # nor runs of no-returns (every NaN was one: 1.2 gaps a scan became 8.6)
    (tmp_path / "plain").mkdir()
    plain = build_twin(room_log, tmp_path / "plain").report
    assert t.report["gaps_per_scan_real"] < 1.5 * plain["gaps_per_scan_real"]
    assert abs(t.report["dropout_auc"] - plain["dropout_auc"]) < 0.005
    assert ret["no_return_rate_real"] == pytest.approx(np.isposinf(real).sum() / (real.size - nan), rel=1e-12)


def test_features_away_from_flagged_beams_by_hand():
    from gradedge.experiments.twin.detectors import MATCH_BEAMS, away_from

    assert MATCH_BEAMS == 2
    beams = np.zeros((2, 12), dtype=bool)
    beams[0, 7] = True
    beams[1, 0] = True
    features = [(np.array([0, 4, 5, 9, 10, 11]), np.zeros(6, dtype=bool)), (np.array([2, 3]), np.array([True, False]))]
    got = away_from(features, beams)
    assert got[0][0].tolist() == [0, 4, 10, 11]  # 5 and 9 are within 2 beams of 7
    assert got[1][0].tolist() == [3] and got[1][1].tolist() == [False]


def test_no_features_leave_no_share_left_out():
    from gradedge.experiments.twin import detectors

    class Scans:  # two scans of 8 beams where a detector finds nothing
        def __len__(self):
            return 2

        def scan(self, k, ranges):
            return ge.Scan(ranges=ranges, variances=np.full(8, 1e-4), angle_min=0.0, angle_increment=0.01,
                           range_min=0.0, range_max=50.0)

    flat = np.full((2, 8), 5.0)
    rows = detectors.feature_gap(Scans(), flat, flat, names=("range_jump",), dynamic=np.ones((2, 8), dtype=bool))
    away = rows["range_jump"]["away_from_dynamic"]
    assert away["real_features_left_out"] is None and away["match_rate_real_in_sim"] is None


def test_seen_through_needs_the_grid_and_reads_its_cells(room_log):
    even, _ = read_log(room_log).halves()
    w = build_map(even, 0.05)
    # a wall point is hit, a point between the path and the bottom wall passed through (beams
    # into the open top return nothing and carve nothing), a point outside the grid neither
    inside = np.array([[2.0, -2.0]])
    wall = w.segments[:1].mean(axis=1)
    far = w.origin[None, :] - 10.0
    assert w.seen_through(inside).tolist() == [True]
    assert w.seen_through(wall).tolist() == [False]
    assert w.seen_through(far).tolist() == [False]
    import dataclasses

    with pytest.raises(ValueError, match="grid_hits"):
        dataclasses.replace(w, grid_hits=None).seen_through(inside)


def test_balanced_accuracy_is_the_mean_of_both_recalls_or_none():
    real = np.array([[1.0, 2.0, np.inf, np.inf]])
    sim = np.array([[1.0, np.inf, np.inf, 3.0]])
    g = gap.return_gap(real, sim)
    assert g["recall_returns"] == 0.5 and g["recall_no_returns"] == 0.5 and g["balanced_hit_accuracy"] == 0.5
    # a log that always returns: no recall on no-returns, so no balanced accuracy (it was the other recall)
    g = gap.return_gap(np.array([[1.0, 2.0]]), np.array([[1.0, np.inf]]))
    assert g["recall_no_returns"] is None and g["balanced_hit_accuracy"] is None and g["hit_agreement"] == 0.5


def test_auc_and_jump_distance_by_hand():
    assert gap.auc(np.array([0.1, 0.2, 0.8, 0.9]), np.array([0, 0, 1, 1])) == 1.0
    assert gap.auc(np.array([0.5, 0.5]), np.array([0, 1])) == 0.5
    assert gap.auc(np.array([0.5]), np.array([1])) is None
    r = np.array([[1.0, 1.0, 3.0, 3.0, 3.0, 3.0, np.inf, 3.0]])
    assert fit.jump_distance(r).tolist() == [[1, 0, 0, 1, 1, 0, 0, 0]]


def test_map_of_a_half_recovers_a_wall_seen_once_per_scan(room_log):
    even, _ = read_log(room_log).halves()
    w = build_map(even, 0.05)
    assert np.percentile(_distance_to_walls(w.segments.mean(axis=1)), 99) <= 0.02


def _run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_end_to_end_and_deterministic(room_log, tmp_path, capsys):
    outs = []
    for k in range(2):
        code, out, err = _run(["twin", str(room_log), "--quick", "--out", str(tmp_path / f"r{k}")], capsys)
        assert code == 0, err
        run = tmp_path / f"r{k}" / "latest"
        for name in ("twin.json", "twin_fit.json", "twin_scene.toml", "twin_walls.ply", "twin_sensor.toml",
                     "poses.csv", "config.toml", "twin_scan.png", "run.json"):
            assert (run / name).is_file(), name
        outs.append((run / "twin.json").read_bytes())
    assert outs[0] == outs[1]
    r = json.loads(outs[0])
    for key in ("hit_agreement", "balanced_hit_accuracy", "dropout_auc", "gaps_per_scan_sim", "gaps_per_scan_real",
                "range_residual_median_m", "range_residual_p90_m", "range_gap", "dynamic_beams", "floor",
                "sigma_fit", "plane_residuals", "detectors", "kendall_tau", "kendall_tau_ci95", "targets"):
        assert key in r, key
    for key in ("by_range", "by_incidence", "by_edge"):
        assert r["range_gap"][key]
    assert set(r["detectors"]) == {"gradient", "range_jump", "breakpoint", "planar"}
    # the diagnostic at the held-out scans' registered poses: the range residuals and match rates
    reg = r["range_gap"]["at_registered_poses"]
    assert set(reg["detectors"]) == set(r["detectors"])
    assert all(0.0 <= row["match_rate_real_in_sim"] <= 1.0 for row in reg["detectors"].values())
    for row in r["detectors"].values():
        for key in ("features_per_scan_sim", "features_per_scan_real", "match_rate_real_in_sim",
                    "match_rate_sim_in_real", "match_rate_own_real_in_sim", "match_rate_own_sim_in_real",
                    "kappa_sim", "kappa_real", "kappa_sim_ci95", "kappa_real_ci95"):
            assert key in row, key
    # the match rates' real-vs-real floor, and the twin on the same scans and beams
    mf = r["floor"]["rendered"]["detectors"]
    assert mf["scans"] > 0 and set(mf["detectors"]) == {"range_jump", "gradient"}
    for row in mf["detectors"].values():
        assert all(0.0 <= v <= 1.0 for v in (*row["real_vs_real"].values(), *row["twin_on_same_scans"].values()))
        assert 0.0 < row["features_checked_share"] <= 1.0
    # the sensor model part by part, its last step the twin itself
    ab = r["match_ablation"]
    assert set(ab) == {"range_jump", "gradient"}
    for name, row in ab.items():
        assert list(row["steps"]) == ["map only", "map + noise", "map + noise + dropouts", "the twin"]
        twin_step = row["steps"]["the twin"]
        assert twin_step["match_rate_real_in_sim"] == r["detectors"][name]["match_rate_real_in_sim"]
        # the twin against a second draw of itself: what its features repeat with the map and poses the same
        itself = row["twin_against_itself"]
        assert set(itself) == {"features_per_scan_again", "match_rate_twin_in_again", "match_rate_again_in_twin",
                               "match_rate_own_twin_in_again", "match_rate_own_again_in_twin"}
        assert all(0.0 <= itself[k] <= 1.0 for k in itself if k.startswith("match_rate"))
    # the second draw is another draw (the filter's features move with the noise), and the
    # jump detector's features are the room's geometry: they come back under it
    again = {name: row["twin_against_itself"] for name, row in ab.items()}
    assert min(v for k, v in again["gradient"].items() if k.startswith("match_rate")) < 1.0
    assert again["range_jump"]["match_rate_twin_in_again"] >= 0.9
    # each missed target's breakdown gathers twin.json's own numbers, the ones that say why
    p90 = r["targets"]["range_residual_p90_m"]["breakdown"]
    assert p90["static_beams_p90_m"] == r["range_gap"]["static"]["p90_m"]
    assert p90["dynamic_share_of_returns"] == r["dynamic_beams"]["share_of_returns"]
    assert p90["rendered_floor_static_p90_m"]["real_vs_real"] == \
        r["floor"]["rendered"]["static"]["real_vs_real"]["range_residual_p90_m"]
    assert p90["at_registered_poses_p90_m"] == reg["range_residual_p90_m"]
    for name in ("range_jump", "gradient"):
        b = r["targets"][f"{name}.match_rate"]["breakdown"]
        assert b["twin_against_itself"] == [again[name]["match_rate_twin_in_again"],
                                            again[name]["match_rate_again_in_twin"]]
        floor_rates = mf["detectors"][name]["real_vs_real"]
        assert b["real_vs_real_across_a_small_move"] == [floor_rates["match_rate_real_in_rendered"],
                                                         floor_rates["match_rate_rendered_in_real"]]
        assert b["at_registered_poses"] == [reg["detectors"][name]["match_rate_real_in_sim"],
                                            reg["detectors"][name]["match_rate_sim_in_real"]]
        away = r["detectors"][name]["away_from_dynamic"]
        assert b["away_from_dynamic"] == [away["match_rate_real_in_sim"], away["match_rate_sim_in_real"]]
    # the scene file the twin writes is a scene the loader reads, with the held-out poses
    from gradedge.scenes import load

    scene = load(tmp_path / "r0" / "latest" / "twin_scene.toml")
    assert scene.objects[0].kind == "mesh" and len(scene.poses) == 22
    # the report shows a twin run as its gap tables, beside an ordinary run's κ table
    code, _, err = _run(["-q", "repeatability", "--scene", "small", "--no-figures", "--out", str(tmp_path / "rep")],
                        capsys)
    assert code == 0, err
    code, out, err = _run(["report", str(tmp_path / "r0" / "latest"), str(tmp_path / "rep" / "latest"),
                           "--out", str(tmp_path / "report")], capsys)
    assert code == 0, err
    assert "the twin of" in out and "| dropout AUC |" in out and "| range_jump |" in out
    assert "twin on the same features" in out and "κ [95 %]" in out  # the floor, and the other run's table
    assert "| range residual p90, dynamic beams left out (m) |" in out and "away from dynamic beams:" in out
    assert "−" not in out.split("## ")[0]  # no κ difference between a twin and a run: nothing to pair
    page = next((tmp_path / "report").glob("*/report.html")).read_text(encoding="utf-8")
    assert "real vs real (floor)" in page and "twin_scan.png" in page
    # another seed: other noise, other bytes
    code, _, err = _run(["twin", str(room_log), "--quick", "--no-protocol", "--no-figure", "--seed", "5",
                         "--out", str(tmp_path / "s5")], capsys)
    assert code == 0, err
    assert (tmp_path / "s5" / "latest" / "twin.json").read_bytes() != outs[0]


def test_the_surface_render_of_a_scan_from_its_own_pose_is_the_scan(room_log):
    # two ways: a beam cast against the segments joining a scan's own returns meets them at
    # those returns (the range to rounding), and nothing where the scan returned nothing
    test = read_log(room_log).halves()[1]
    for i in range(len(test)):
        r = test.ranges[i]
        rs = gap.render_surface(r, test.origins[i], test.headings[i], test.origins[i], test.headings[i],
                                test.angle_min, test.angle_increment)
        hit = np.isfinite(rs)
        assert not (hit & ~np.isfinite(r)).any()
        np.testing.assert_allclose(rs[hit], r[hit], rtol=0, atol=1e-9)
        assert hit.sum() >= 0.95 * np.isfinite(r).sum()  # a lone return joins no segment


def test_the_match_floor_of_a_scan_against_itself_is_one_and_falls_with_a_shift(room_log):
    from gradedge.experiments.twin.detectors import feature_floor

    test = read_log(room_log).halves()[1]
    own = [(i, i, 0.0, np.full(test.n_beams, np.nan),
            gap.render_surface(test.ranges[i], test.origins[i], test.headings[i], test.origins[i], test.headings[i],
                               test.angle_min, test.angle_increment))
           for i in range(len(test))]
    same = feature_floor(test, own, test.ranges)
    shifted = feature_floor(test, own, np.roll(test.ranges, 6, axis=1))  # every feature 6 beams off
    for name in ("range_jump", "gradient"):
        row = same["detectors"][name]
        assert row["features_per_scan_real"] > 0.5
        assert set(row["real_vs_real"].values()) == {1.0} and set(row["twin_on_same_scans"].values()) == {1.0}
        assert max(shifted["detectors"][name]["twin_on_same_scans"].values()) < 0.2
        assert set(shifted["detectors"][name]["real_vs_real"].values()) == {1.0}  # the floor is the scans'
    # the real halves of the static room: a render 0.25 m away finds nearly every feature
    build, test = read_log(room_log).halves()
    floor = feature_floor(test, gap.rendered_pairs(test, build), test.ranges)
    assert floor["scans"] == len(test)
    assert min(floor["detectors"]["range_jump"]["real_vs_real"].values()) >= 0.9
    assert 0.5 <= floor["detectors"]["range_jump"]["features_checked_share"] <= 1.0


def test_the_surface_render_from_another_pose_is_the_walls_closed_form():
    # a straight wall y = 6 seen from the origin, rendered from 0.2 m away and turned 3
    # degrees: each beam that meets the seen part of the wall reads its exact range there
    from tests.helpers import ray_polygon

    inc, n = math.radians(0.5), 361
    angle_min = -math.pi / 2
    wall = np.array([[-30.0, 6.0], [30.0, 6.0]])
    bearings = angle_min + inc * np.arange(n)
    seen = ray_polygon(wall, [0.0, 0.0], bearings, closed=False)
    origin, heading = np.array([0.2, -0.1]), math.radians(3.0)
    got = gap.render_surface(seen, np.zeros(2), 0.0, origin, heading, angle_min, inc)
    exact = ray_polygon(wall, origin, heading + bearings, closed=False)
    x_hit = origin[0] + exact * np.cos(heading + bearings)  # where the exact beam meets the wall
    inside = np.isfinite(exact) & (np.abs(x_hit) < 27.0)  # away from the wall's ends
    hit = np.isfinite(got)
    assert hit.sum() > 150 and not (hit & ~np.isfinite(exact)).any()
    np.testing.assert_allclose(got[hit & inside], exact[hit & inside], rtol=1e-12, atol=1e-9)


def test_the_report_reads_a_twin_run_only_complete_and_never_crashes_on_its_values(tmp_path, capsys):
    def folder(name, twin, complete=True):
        d = tmp_path / name
        d.mkdir()
        (d / "twin.json").write_text(json.dumps(twin), encoding="utf-8")
        if complete is not None:
            (d / "run.json").write_text(json.dumps({"complete": complete}), encoding="utf-8")
        return d

    # tables where none is expected, a saved "met" of no use: shown as "—", and "met" recomputed
    odd = {"targets": {"dropout_auc": {"target": ">= 0.85", "met": True}, "range_residual_p90_m": []},
           "dropout_auc": 0.5, "kendall_tau": 0.5, "kendall_tau_ci95": [1.0], "log": "not a table",
           "mixed_returns": [1], "detectors": {"a": {"kappa_real": 0.1, "kappa_real_ci95": [0.0]}},
           "floor": {"rendered": {"detectors": {"detectors": {"a": []}}}}}
    code, out, err = _run(["report", str(folder("odd", odd)), "--out", str(tmp_path / "rep")], capsys)
    assert code == 0, err
    assert "| a | — / — |" in out and "0.100 [—, —]" in out and "0.50 [—, —]" in out
    assert "| dropout AUC | 0.500 | >= 0.85 | no |" in out  # the file's "met": true contradicted its value
    # numbers no twin run writes are refused in one line naming the key (they once printed as given)
    for name, bad, key in (("share", {"hit_agreement": 1.5}, "hit_agreement must be a finite number in [0, 1]"),
                           ("nan", {"dropout_auc": float("nan")}, "dropout_auc must be a finite number in [0, 1]"),
                           ("count", {"detectors": {"a": {"features_per_scan_real": -5}}},
                            "detectors.a.features_per_scan_real must be a finite number >= 0"),
                           ("text", {"detectors": {"a": {"features_per_scan_real": "many"}}},
                            "detectors.a.features_per_scan_real must be a number, got 'many'"),
                           ("row", {"detectors": {"b": 3}}, "detectors.b must be a table")):
        code, out, err = _run(["report", str(folder(name, bad)), "--out", str(tmp_path / "rep")], capsys)
        assert code == 2 and err.count("\n") == 1 and key in err and "twin.json" in err, err
    for name, twin, complete, words in (("list", [1, 2], True, "twin.json: not a twin.json (a JSON object of gaps "
                                                                 "expected, got list)"),
                                        ("killed", {}, False, "run.json: expected \"complete\": true"),
                                        ("bare", {}, None, "run.json: missing; only a complete result")):
        code, out, err = _run(["report", str(folder(name, twin, complete)), "--out", str(tmp_path / "rep")], capsys)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
        assert f"{name}/{words}" in err, err


def test_flags_that_cannot_apply_are_refused_before_the_log_is_read(room_log, tmp_path, capsys):
    # a bad seed failed after ~3 s with no flag named; a bag's topic on a CARMEN log was
    # reported by the range-noise estimate that first used it
    for argv, words in ((["twin", str(room_log), "--seed", "-1"], "--seed: expected a whole number from 0 to 2**63"),
                        (["twin", str(room_log), "--seed", str(2**64)], "--seed: expected a whole number"),
                        (["twin", str(room_log), "--topic", "/scan"], "--topic: only for ROS bags;"),
                        (["repeatability", "--log", str(room_log), "--pose-topic", "/odom"],
                         "--pose-topic: only for ROS bags;"),
                        (["detect", str(room_log), "--topic", "/scan"], "--topic: only for ROS bags;")):
        out = tmp_path / "out"
        code, _, err = _run([*argv, "--out", str(out)], capsys)
        assert code == 2 and err.count("\n") == 1 and words in err and not out.exists(), err


def test_a_lenient_read_says_what_it_skipped_and_the_config_holds_every_option(room_log, tmp_path, capsys):
    lines = room_log.read_text().splitlines(keepends=True)
    k = next(i for i, line in enumerate(lines) if line.startswith("ROBOTLASER1"))
    cut = tmp_path / "cut.log"
    cut.write_text("".join(lines[:k] + [lines[k][:60] + "\n"] + lines[k + 1:]))
    code, _, err = _run(["twin", str(cut), "--lenient", "--quick", "--no-protocol", "--no-figure",
                         "--range-sigma", "0.01", "--out", str(tmp_path / "t")], capsys)
    assert code == 0, err
    assert "gradedge: warning:" in err and "1 bad line(s) skipped (--lenient)" in err
    run = tmp_path / "t" / "latest"
    log = json.loads((run / "twin.json").read_text())["log"]
    assert log["skipped"] == 1 and f"{cut}:{k + 1}:" in log["skipped_lines"][0]
    import tomllib

    cfg = tomllib.loads((run / "config.toml").read_text())["twin"]
    assert cfg == {"log": str(cut.resolve()), "resolution": 0.03, "seed": 0, "backend": "pybullet", "protocol": False,
                   "quick": True, "register": True, "figure": False, "lenient": True, "range_sigma": "0.01"}


def test_bad_input_errors_name_the_file(tmp_path, capsys):
    code, _, err = _run(["twin", str(tmp_path / "nope.log"), "--out", str(tmp_path)], capsys)
    assert code == 2 and "nope.log" in err and "no such file" in err
    # a log without poses
    scans = make_scans(6)
    unposed = [type(s)(ranges=s.ranges, variances=s.variances, angle_min=s.angle_min,
                       angle_increment=s.angle_increment, range_min=0.0, range_max=50.0, meta=s.meta) for s in scans]
    path = tmp_path / "unposed.log"
    gio.write_carmen(path, unposed, record="RAWLASER1", no_return_code=81.91)
    code, _, err = _run(["twin", str(path), "--range-sigma", "0.01", "--out", str(tmp_path)], capsys)
    assert code == 2 and "unposed.log" in err and "has no pose" in err and "VERTEX2" in err, err
    # too few scans
    path = tmp_path / "short.log"
    gio.write_carmen(path, make_scans(3), no_return_code=81.91)
    code, _, err = _run(["twin", str(path), "--range-sigma", "0.01", "--out", str(tmp_path)], capsys)
    assert code == 2 and "short.log" in err and "at least 4" in err, err
    # a bad map resolution
    path = tmp_path / "ok.log"
    gio.write_carmen(path, make_scans(8), no_return_code=81.91)
    code, _, err = _run(["twin", str(path), "--resolution", "0", "--out", str(tmp_path)], capsys)
    assert code == 2 and "resolution" in err, err


def test_protocol_settings_of_quick_keep_the_headline():
    from gradedge.experiments.scoring import protocol

    s = ProtocolSettings(eps_m=(0.2,), counts=(20,))
    assert protocol.HEADLINE_EPS_M in s.eps_m and protocol.HEADLINE_COUNT in s.counts


def test_fr079_twin_of_its_first_scans(fr079, tmp_path):
    t = build_twin(fr079, tmp_path, max_scans=160)
    r = t.report
    assert r["sensor"]["beams"] == 360 and abs(r["sensor"]["angle_increment_deg"] - 0.5) < 1e-3
    assert r["sensor"]["range_max_m"] == 50.0 and r["log"]["range_quantum_m"] == 0.01
    assert 0.002 <= t.noise.sigma0 <= 0.01  # a SICK LMS at cm resolution: mm, not cm
    assert r["hit_agreement"] >= 0.9 and r["range_residual_median_m"] <= 0.05
    assert r["dropout_auc"] >= 0.7


def test_a_log_too_short_for_the_protocol_is_refused_before_the_map(tmp_path, capsys):
    # it failed after the map was built, naming a temporary file and flags twin does not have
    log = tmp_path / "short.log"
    gio.write_carmen(log, make_scans(6), no_return_code=81.91)
    out = tmp_path / "out"
    code, _, err = _run(["twin", str(log), "--quick", "--no-figure", "--out", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert f"{log}: its held-out half (3 scans" in err and "--no-protocol" in err and "gradedge-twin-" not in err
    assert not out.exists()
