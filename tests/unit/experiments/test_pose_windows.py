"""A multi-beam scene's poses in windows of nearby poses (``[protocol] poses_per_window``,
:func:`gradedge.experiments.sources.frames.pose_groups`): the same scans as in one
window of every pose, each group at every realisation, the option refused where it
does not apply."""

import numpy as np
import pytest

import gradedge.scenes as scenes
from gradedge.experiments.config import ConfigError
from gradedge.experiments.run_config import ProtocolTable, RunConfig, load_run_config
from gradedge.experiments.sources.frames import SceneSource, pose_groups


@pytest.mark.parametrize("n, size, groups", [
    (6, None, [[0, 1, 2, 3, 4, 5]]),
    (6, 6, [[0, 1, 2, 3, 4, 5]]),
    (6, 9, [[0, 1, 2, 3, 4, 5]]),
    (6, 3, [[0, 1, 2], [3, 4, 5]]),
    (7, 3, [[0, 1, 2], [3, 4, 5, 6]]),  # a last pose alone has no pair: it joins the window before
    (8, 3, [[0, 1, 2], [3, 4, 5], [6, 7]]),
    (4, 2, [[0, 1], [2, 3]]),
])
def test_pose_groups(n, size, groups):
    assert pose_groups(n, size) == groups


@pytest.mark.parametrize("size", [1, 0, -2, 2.5, True, "3"])
def test_pose_groups_refuse_what_is_no_window_size(size):
    with pytest.raises(ValueError, match="poses_per_window must be a whole number >= 2"):
        pose_groups(6, size)


#: Four poses round a block on a small uneven ground: cheap sweeps with something to see.
ROUTE = {"scene": {"name": "route", "poses_deg": [[0.0, 0.0, 0.0], [1.0, 0.5, 10.0], [2.0, 0.0, -10.0],
                                                  [3.0, 0.5, 5.0]]},
         "objects": [{"name": "H", "kind": "block", "pose": {"x": 8.0, "y": 0.0},
                      "params": {"length": 3.0, "width": 2.0, "height": 4.0}},
                     {"name": "G", "kind": "terrain", "pose": {"x": 0.0, "y": 0.0}, "seed": 3,
                      "params": {"length": 30.0, "width": 30.0, "amplitude": 0.2, "resolution": 2.0}}]}


def test_grouped_windows_hold_the_same_scans_group_by_group():
    import gradedge.sim as sim

    scene, sensor = scenes.from_dict(ROUTE), sim.sensor_preset("vlp16")
    whole = list(SceneSource(scene, sensor, seed=3, repeats=2, visibility=False).windows())
    grouped = list(SceneSource(scene, sensor, seed=3, repeats=2, visibility=True, poses_per_window=2).windows())
    # group by group, each at every realisation: poses 0-1 at r = 0, 1, then poses 2-3
    assert [w.index for w in grouped] == [0, 1, 2, 3]
    assert [[f.pose for f in w.frames] for w in grouped] == [[tuple(whole[0].frames[i].pose) for i in g]
                                                             for g in ([0, 1],) * 2 + ([2, 3],) * 2]
    for w, (r, g) in zip(grouped, [(0, 0), (1, 0), (0, 2), (1, 2)]):
        for k, f in enumerate(w.frames):  # pose g + k at realisation r: the scan of the ungrouped run
            ref = whole[r].frames[g + k]
            assert f.index == ref.index
            assert all(np.array_equal(a.ranges, b.ranges, equal_nan=True) for a, b in zip(f.rings, ref.rings))
        # visibility between the window's own poses only, some of it seen from the other
        assert [v.shape for v in w.visible] == [(2, len(f.points)) for f in w.frames]
        assert all(np.array_equal(v[k], f.valid) for k, (v, f) in enumerate(zip(w.visible, w.frames)))
        assert all(v[1 - k].any() for k, v in enumerate(w.visible))


def test_a_2d_scene_refuses_groups_of_poses():
    with pytest.raises(ValueError, match="groups a multi-beam scene's poses"):
        SceneSource(scenes.load("paper_outdoor"), poses_per_window=2)


def test_the_config_key_is_checked_saved_and_refused_where_it_does_not_apply(tmp_path):
    with pytest.raises(ConfigError, match=r"\[protocol\]: poses_per_window: expected a value >= 2"):
        ProtocolTable(poses_per_window=1)
    assert "poses_per_window" not in ProtocolTable().to_dict()  # unset: absent (TOML has no null)
    assert ProtocolTable(poses_per_window=4).to_dict()["poses_per_window"] == 4
    run = load_run_config(None, ["protocol.poses_per_window=4"], sensor="vlp16").check()
    assert run.protocol.poses_per_window == 4
    assert RunConfig.from_dict(run.to_dict()).protocol.poses_per_window == 4
    for kw in ({}, {"log": str(tmp_path / "x.log")}):  # a 2-D scene, a log
        with pytest.raises(ConfigError, match="groups a multi-beam scene's poses into windows"):
            load_run_config(None, ["protocol.poses_per_window=4"], **kw).check()


def test_a_long_window_whose_groups_cannot_be_searched_says_how_to_cut_it(monkeypatch, tmp_path, capsys):
    from gradedge.experiments import cli
    from gradedge.experiments.pipeline import three_d_run
    from gradedge.experiments.scoring.cliques import budget_message

    poses = ", ".join(f"[{0.5 * k}, {0.3 * (k % 2)}, {5.0 * k}]" for k in range(9))
    path = tmp_path / "route.toml"  # ROUTE with nine poses
    path.write_text(f"""[scene]
name = "route9"
poses_deg = [{poses}]

[[objects]]
name = "H"
kind = "block"
pose = {{ x = 8.0, y = 0.0 }}
params = {{ length = 3.0, width = 2.0, height = 4.0 }}
""", encoding="utf-8")

    def too_dense(points, radii):
        raise ValueError(budget_message(9, 2_000_000))

    monkeypatch.setattr(three_d_run, "associate_radii", too_dense)
    argv = ["-q", "repeatability3d", "--scene", str(path), "--sensor", "sick", "--set", "protocol.enabled=false",
            "--no-figures", "--out", str(tmp_path / "out")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "search nodes" in err and "a window of 9 poses" in err and "protocol.poses_per_window=6" in err, err
    assert err.count("\n") == 1
