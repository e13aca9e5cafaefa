"""Where scans come from, as one protocol: sources of frames grouped in windows.

A **frame** is what one vehicle pose gives: its pose, one :class:`gradedge.Scan` per
ring (one for a 2-D scanner, sixteen for a VLP-16), the world point of every sample
and, in simulation, each ring's true discontinuities.  A **window** is a set of frames
of one place from different poses — what repeatability is measured over — with, for
every frame, which of its samples each pose of the window can see.

* :class:`SceneSource` simulates a scene (a 2-D :class:`sim.Ladar` or a multi-beam
  :class:`sim.MultiBeamLadar`): one window per noise realisation of the scene's poses
  (``repeats``; realisation 0 is the paper's experiment, pose ``i`` drawing from
  ``default_rng([seed, i])``, realisation ``r > 0`` from ``[seed, i, r]``).  Visibility
  comes from the meshes: a ray from the other pose that reaches the sample's place.
* :class:`LogSource` reads a real log (CARMEN or ROS bag) scan by scan and cuts its
  trajectory into windows of scans ``spacing`` of travel apart
  (:mod:`gradedge.experiments.sources.log_windows`).  Visibility comes from the scans
  themselves: a place is visible from pose j when scan j's return along its bearing
  does not end in front of it (:func:`gradedge.experiments.sources.log_windows.visible_in_scan`).

A run (:func:`gradedge.experiments.pipeline.run.run`) iterates ``source.windows()``
whatever the source is; nothing downstream asks which kind it is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

import gradedge as ge

__all__ = ["Frame", "Window", "SceneSource", "LogSource", "sample_candidates", "VISIBILITY_TOLERANCE"]

#: How far short of a sample's place the ray from another pose may stop and the place
#: still count as visible (m): the sample spacing at the shipped scenes' ranges
#: (0.09-0.10 m at 20-23 m), so that a place on a corner's far face, a sample away from
#: the corner, still counts as seen; the real logs' tolerance behind a return is the same.
VISIBILITY_TOLERANCE = 0.1


@dataclass(frozen=True, eq=False)
class Frame:
    """One pose of a source.

    Attributes
    ----------
    index : int
        The frame's index in its source: the pose index of a scene, the scan index of
        a log.
    pose : (3,) float
        Vehicle pose (x m, y m, heading rad).
    rings : tuple of gradedge.Scan
        One scan per ring (one for a 2-D scanner).
    points : (n, d) float
        World point of every sample of every ring, rings in order (d = 2 for a 2-D
        scanner, 3 for a multi-beam one); non-finite where there is no return.
    ring_starts : (R + 1,) int
        Ring k's samples are ``points[ring_starts[k]:ring_starts[k + 1]]``.
    origin : (d,) float
        The sensor's position (m).
    truth : tuple or None
        Per ring, the simulator's truth of that ring (a :class:`sim.ScanTruth` for a
        2-D scanner); None for real data.
    scene : gradedge.scenes.Scene or None
        The simulated scene (its view-independent truth points), None for real data.
    sweep : gradedge.sim.Sweep or None
        A multi-beam sensor's sweep the rings came from (None for a 2-D scanner).
    """

    index: int
    pose: tuple
    rings: tuple
    points: np.ndarray
    ring_starts: np.ndarray
    origin: np.ndarray
    truth: tuple | None = None
    scene: object = None
    sweep: object = None

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: the valid samples of every ring (REP 117, limits, variance)."""
        return np.concatenate([s.valid for s in self.rings])

    @property
    def dimension(self) -> int:
        return int(self.points.shape[1])


@dataclass(frozen=True, eq=False)
class Window:
    """Frames of one place: ``visible[i]`` is frame i's (P, n_i) bool visibility, row j
    telling which of its samples pose j sees."""

    index: int
    frames: list
    visible: list = field(default_factory=list)


def sample_candidates(frame: Frame) -> np.ndarray:
    """(n,) bool: the samples a detector's own feature could lie on, where chance draws
    its features — every valid sample but those the ``null`` detector marks (a return
    beside no return: a free edge, never an own feature).  Drawing from the same
    samples a detector (the ``random`` control) fires on is what makes chance the
    score of random placement: drawing from surface interiors only scored a random
    detector below chance where surfaces are narrow (trunks)."""
    from gradedge.experiments.scoring.features import free_features

    out = []
    for s in frame.rings:
        v = s.valid.copy()
        v[free_features(s, "near", True).index] = False
        out.append(v)
    return np.concatenate(out)


def _frame_2d(index: int, scan: ge.Scan, truth=None, scene=None) -> Frame:
    x, y = scan.sensor_xy()
    return Frame(index, tuple(float(v) for v in scan.pose), (scan,), scan.points(), np.array([0, len(scan)]),
                 np.array([x, y]), None if truth is None else (truth,), scene)


def _frame_3d(index: int, sweep, pose, truth=None, scene=None) -> Frame:
    pts = np.concatenate([sweep.points(k) for k in range(sweep.n_rings)])
    starts = np.concatenate([[0], np.cumsum([len(s) for s in sweep.rings])])
    return Frame(index, tuple(float(v) for v in pose), tuple(sweep.rings), pts, starts,
                 np.asarray(sweep.origin, dtype=np.float64), None if truth is None else (truth,), scene, sweep)


def pose_groups(n: int, size: int | None) -> list[list[int]]:
    """The pose indices of each window of :class:`SceneSource`: ``range(n)`` in runs of
    ``size`` (>= 2), a last run of one pose joined to the one before; one run of all
    ``n`` for None (or ``size >= n``)."""
    if size is not None and (isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2):
        raise ValueError(f"poses_per_window must be a whole number >= 2, got {size!r}")
    if size is None or size >= n:
        return [list(range(n))]
    groups = [list(range(a, min(a + size, n))) for a in range(0, n, size)]
    if len(groups[-1]) == 1:
        last = groups.pop()
        groups[-1] += last
    return groups


class SceneSource:
    """A simulated scene as a source of windows (module docstring).

    Parameters
    ----------
    scene : gradedge.scenes.Scene
    ladar : sim.LadarConfig or sim.SensorConfig
        A 2-D ladar's config, or a multi-beam sensor's (:func:`sim.sensor_preset`).
    seed : int
    repeats : int
        Noise realisations of the scene's poses, one window each (>= 1).
    backend : str
        Ray casting: ``"pybullet"`` or ``"embree"`` (:class:`sim.World`).
    crease_deg : float
        The smallest crease angle a 2-D scan's truth records (deg); a run's truth at a
        larger angle keeps the creases that turn more.  Fixed, never derived from the
        scans, so that every run is scored against the same truth whatever its noise.
    visibility : bool
        Cast each window's per-sample visibility (:attr:`Window.visible`, what the
        per-feature protocol needs); False leaves it empty.
    truth_visibility : bool
        2-D: also cast which of the scene's view-independent truth points each pose sees,
        in the same world (:func:`gradedge.sim.scene_truth_visibility`), into
        :attr:`truth_visible` ((t, P) bool) as realisation 0 is made.
    edge_truth_deg : float or None
        Multi-beam: each frame's truth is the mesh edges its rings see
        (:func:`gradedge.sim.edge_truth.sweep_truth`, creases beyond this angle); None: none.
    progress : callable or None
        Called as ``progress(1)`` after each frame is made.
    poses_per_window : int or None
        Multi-beam: the scene's poses, in their order, in windows of this many (>= 2;
        a remainder of one pose joins the window before it), each group's realisations
        one after another, so that one group's casts are held at a time (a long
        sequence of poses compared pose to nearby pose, not every pose to every other);
        None: every pose in each window.
    """

    kind = "scene"

    def __init__(self, scene, ladar=None, seed: int = 0, repeats: int = 1, backend: str = "pybullet",
                 crease_deg: float = 10.0, visibility: bool = True, truth_visibility: bool = False,
                 edge_truth_deg: float | None = None, progress=None, poses_per_window: int | None = None):
        import gradedge.sim as sim

        if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
            raise ValueError(f"repeats must be a whole number >= 1, got {repeats!r}")
        if len(scene.poses) < 2:
            raise ValueError(f"scene {scene.name!r} has {len(scene.poses)} vehicle pose(s); repeatability needs "
                             "at least 2")
        self.scene, self.seed, self.repeats, self.backend = scene, int(seed), repeats, backend
        self.crease_deg = float(crease_deg)
        self.ladar = sim.LadarConfig() if ladar is None else ladar
        self.multibeam = isinstance(self.ladar, sim.SensorConfig)
        self.name = scene.name
        self.visibility, self.truth_visibility = bool(visibility), bool(truth_visibility)
        self.edge_truth_deg, self.progress = edge_truth_deg, progress
        self.truth_visible = None
        self.groups = pose_groups(len(scene.poses), poses_per_window)
        if len(self.groups) > 1 and not self.multibeam:
            raise ValueError("poses_per_window groups a multi-beam scene's poses; a 2-D scene's paper counts score "
                             "every pose against the scene's truth")

    @property
    def dimension(self) -> int:
        return 3 if self.multibeam else 2

    def _rng(self, pose: int, repeat: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, pose] if repeat == 0 else [self.seed, pose, repeat])

    def windows(self) -> Iterator[Window]:
        import gradedge.sim as sim

        with sim.World(self.scene, backend=self.backend) as world:
            if self.multibeam:
                device = sim.MultiBeamLadar(self.ladar)
                edges = None
                if self.edge_truth_deg is not None:
                    from gradedge.sim.edge_truth import scene_edges

                    edges = scene_edges(self.scene, self.edge_truth_deg)
            else:
                device = sim.Ladar(self.ladar)
            # The cast and the truth are geometry: realisations of a pose differ only in
            # their noise (Ladar.measure's draws), so each pose is cast, and its truth
            # found, once, as realisation 0 is made; later ones reuse both.
            geometry, truth = [None] * len(self.scene.poses), [None] * len(self.scene.poses)
            for gi, r, group in ((gi, r, g) for gi, g in enumerate(self.groups) for r in range(self.repeats)):
                frames = []
                for i in group:
                    pose = self.scene.poses[i]
                    # frames are numbered through the run: realisation 0 keeps the pose
                    # index (the paper's experiment), each later one its own numbers, so a
                    # random control seeded by the frame differs between realisations
                    k = r * len(self.scene.poses) + i
                    if geometry[i] is None:
                        geometry[i] = device.geometry(world, pose)
                    g, t = geometry[i], truth[i]
                    if self.multibeam:
                        sweep = device.measure(g, self._rng(i, r))
                        if r == 0 and edges is not None:
                            t = self._edge_truth(world, sweep, edges)
                        frames.append(_frame_3d(k, sweep, pose, t, self.scene))
                    else:
                        scan = device.measure(g, self._rng(i, r))
                        if r == 0:
                            t = sim.scan_truth(scan, self.scene, crease_deg=self.crease_deg)
                        frames.append(_frame_2d(k, scan, t, self.scene))
                    # the last realisation of this pose: its cast and truth are not needed again
                    last = r == self.repeats - 1
                    geometry[i], truth[i] = (None, None) if last else (g, t)
                    if self.progress is not None:
                        self.progress(1)
                w = gi * self.repeats + r
                if r == 0 and self.truth_visibility and not self.multibeam:
                    self.truth_visible = sim.scene_truth_visibility(self.scene, world, ladar=device)
                if not self.visibility:
                    yield Window(w, frames, [])
                    continue
                # Visibility is geometry: the same bearings from the same poses meet the same
                # surfaces in every realisation (the noise moves a point by millimetres), so
                # it is cast once, from realisation 0, and masked by each one's valid samples.
                if r == 0:
                    first = self._visibility(world, frames)
                vis = []
                for i, (f, v0) in enumerate(zip(frames, first)):
                    v = v0 & f.valid[None, :]
                    v[i] = f.valid
                    vis.append(v)
                yield Window(w, frames, vis)

    def _edge_truth(self, world, sweep, edges):
        from gradedge.sim.edge_truth import sweep_truth

        c = self.ladar
        return sweep_truth(world, self.scene, sweep.origin, c.elevations, c.range_min, c.range_max,
                           self.edge_truth_deg, edges)

    def _visibility(self, world, frames) -> list:
        import gradedge.sim as sim

        poses = [f.pose for f in frames]
        if not self.multibeam:
            return sim.scan_visibility(world, [f.rings[0] for f in frames], poses, self.ladar,
                                       min_tolerance=VISIBILITY_TOLERANCE)
        from gradedge.sim.edge_truth import visible_points

        out = []
        for i, f in enumerate(frames):
            vis = np.zeros((len(frames), len(f.points)), dtype=bool)
            ok = f.valid & np.all(np.isfinite(f.points), axis=1)
            for j, g in enumerate(frames):
                if j == i:
                    vis[j] = ok
                elif ok.any():
                    # in the other sensor's range (its limits; its rings' elevations are not
                    # checked: a place between two rings counts as seen)
                    vis[j, ok] = visible_points(world, g.origin, f.points[ok], self.ladar.range_min,
                                                self.ladar.range_max, margin=VISIBILITY_TOLERANCE)
            out.append(vis)
        return out


class LogSource:
    """A real log as a source of windows (module docstring).

    Parameters
    ----------
    path : path
        A CARMEN log or a ROS bag whose scans have poses.
    read : gradedge.experiments.sources.log_config.ReadOptions or None
    windows : gradedge.experiments.sources.log_config.WindowConfig or None
    tolerance : float
        How far behind scan j's return a place may lie and still count as visible
        from pose j (m): the range noise and the sample spacing.
    visibility : bool
        Compute each window's per-sample visibility (:attr:`Window.visible`); False
        leaves it empty.
    progress : callable or None
        Called as ``progress(scans=1)`` for each scan read, ``progress(windows=1)`` for
        each window made.

    The log is streamed scan by scan, never loaded whole.  As :meth:`windows` runs it
    records ``trajectory`` ((n, 3) poses of every posed scan read), ``trajectory_index``
    (their log indices), ``chain`` (log indices of the scans ``spacing`` apart),
    ``travel`` (chain scan's log index -> travel from the first posed scan, m) and
    ``stopped_early`` (``max_windows`` reached); once exhausted, ``stats`` holds the
    reader's statistics, ``read_used`` the read options with σ resolved and
    ``noise_estimate`` the σ estimate when they asked for one.

    Raises
    ------
    gradedge.io.LogError
        A scan without a pose, or the reader's error.
    ValueError
        A log that gives no window (:func:`~gradedge.experiments.sources.log_windows.no_window_reason`).
    """

    kind = "log"
    dimension = 2

    def __init__(self, path, read=None, windows=None, tolerance: float = VISIBILITY_TOLERANCE,
                 visibility: bool = True, progress=None):
        from gradedge.experiments.sources.log_config import ReadOptions, WindowConfig

        self.path = path
        self.read = ReadOptions() if read is None else read
        self.window_config = WindowConfig() if windows is None else windows
        self.tolerance = float(tolerance)
        self.visibility, self.progress = bool(visibility), progress
        self.stats = self.read_used = self.noise_estimate = None
        self.trajectory, self.trajectory_index, self.chain, self.travel = [], [], [], {}
        self.stopped_early = False
        self.estimate_s = 0.0  # seconds the noise estimate took
        self.name = str(path)

    def windows(self) -> Iterator[Window]:
        import gradedge.io as gio
        from gradedge.experiments.sources.log_windows import Chain, no_window_reason, scan_index

        t0 = time.perf_counter()
        self.read_used, self.noise_estimate = self.read.resolve(self.path)
        self.estimate_s = time.perf_counter() - t0
        reader = self.read_used.open(self.path)
        cfg = self.window_config
        chain = Chain(cfg.spacing)
        pending: list[Frame] = []  # chain frames not yet consumed by every window they belong to
        to_skip = 0  # chain scans between windows when stride > window
        count = 0
        traj, traj_index = [], []
        for k, scan in enumerate(reader):
            s_index = scan_index(scan, k)
            if self.progress is not None:
                self.progress(scans=1)
            if scan.pose is None:
                note = scan.meta.get("pose_note")
                raise gio.LogError(self.path, None, (
                    f"scan {s_index} has no pose; the repeatability experiment needs poses (CARMEN: VERTEX2 or "
                    f"logged ones; bags: nav_msgs/Odometry or /tf, --pose-topic)" + (f": {note}" if note else "")))
            traj.append(scan.pose)
            traj_index.append(s_index)
            if not chain.offer(scan.pose[:2]):
                continue
            self.chain.append(s_index)
            if to_skip:
                to_skip -= 1
                continue
            self.travel[s_index] = chain.travel
            pending.append(_frame_2d(s_index, scan))
            if len(pending) < cfg.window:
                continue
            frames = pending[:cfg.window]
            yield Window(count, frames, self._visibility(frames) if self.visibility else [])
            count += 1
            if self.progress is not None:
                self.progress(windows=1)
            pending = pending[cfg.stride:]
            to_skip = max(0, cfg.stride - cfg.window)
            if cfg.max_windows is not None and count >= cfg.max_windows:
                self.stopped_early = True
                break
        self.stats = reader.stats
        self.trajectory = np.array(traj, dtype=np.float64).reshape(-1, 3)
        self.trajectory_index = np.array(traj_index, dtype=np.int64)
        if count == 0:
            raise ValueError(no_window_reason(self.path, len(traj), chain.travel, cfg, reader.stats))

    def _visibility(self, frames) -> list:
        from gradedge.experiments.sources.log_windows import visible_in_scan

        vis = []
        for i, f in enumerate(frames):
            v = np.zeros((len(frames), len(f.points)), dtype=bool)
            ok = f.valid & np.all(np.isfinite(f.points), axis=1)
            for j, g in enumerate(frames):
                s = g.rings[0]
                v[j, ok] = ok[ok] if j == i else visible_in_scan(
                    f.points[ok], g.origin, s.heading(), s.angle_min, s.angle_increment, s.ranges, self.tolerance)
            vis.append(v)
        return vis
