"""Which of a scene's true discontinuities each vehicle pose can see.

``scene.truth`` lists view-independent discontinuities (wall ends and corners,
the enclosure's opening, building and car corners, posts) whether or not any pose
sees them: the back corners of a slab, hidden behind the slab itself, are listed
too.  :func:`truth_visibility` tells, for each truth point and each pose, whether
the point is in the sensor's line of sight; scoring should count only points seen
(from one pose, or from all poses, as the experiment asks).

The rule
--------
Sensor S = (x, y, h) of a pose, truth point Q = (qx, qy, h), both at the one
height h the scan is taken at (:meth:`gradedge.sim.LadarConfig.height_for`; the truth
points are plan positions, given at ``scene.scan_height``).  Let d = |Q - S| and
the point's tolerance ``tol = max(min_tolerance, radius + margin)`` (defaults
5 cm and 3 cm).  Q is visible from S when all hold:

1. **range**: ``range_min <= d - radius <= range_max``, the range a beam would
   measure there (a post's surface, not its centre), with the ladar's limits;
   d ≈ 0 (sensor on the point) is not visible;
2. **height**: Q's object reaches height h (its mesh's z extent contains h): a
   truth point of a wall lower than a raised sensor is not on any surface there;
3. **field of view** (partial sweeps): Q's bearing from the heading lies in
   ``[angle_min, angle_min + fov]``;
4. **line of sight**: nothing is hit on the segment from S towards Q that stops
   ``tol`` short of Q.

Why stop short instead of casting to Q: Q lies *on* its own object's surface (a
wall end's corner is a vertex of that wall's mesh; a post's centre is ``radius``
inside its surface), so a ray to Q always ends on the object Q belongs to, often
a hair before Q (rounding, Bullet's ~1e-4 edge tolerance, a ray that grazes the
face the corner closes, a rock end's front point interpolated linearly between
mesh rows).  Stopping ``tol`` short makes "the first hit is Q's own object within
``tol`` of Q" and "no hit at all" the same answer, in one cast: the first hit
before ``d - tol`` is an occluder whichever object it is, Q's own object included
(a back corner is hidden by the slab it belongs to: the ray runs through the
slab's whole thickness, far more than ``tol``).  The price: an occluder within
``tol`` of Q is ignored (two objects that touch at Q).

A sensor inside an object sees nothing (its rays hit the object's back faces at
once); :meth:`gradedge.sim.Ladar.scan` refuses such a pose, this function just answers
False.  Tilted scans (elevation != 0) are treated as horizontal at the sensor
height: the answer is the line of sight in that plane.
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.sim.world import World

__all__ = ["truth_visibility", "scene_truth_visibility", "scan_visibility", "MIN_TOLERANCE", "TOLERANCE_MARGIN"]

#: Least distance (m) before a truth point at which the line-of-sight ray stops.
MIN_TOLERANCE = 0.05
#: Added to a truth point's ``radius`` (m) for its tolerance.
TOLERANCE_MARGIN = 0.03
# Sensor this close to a point (m): the point has no defined bearing; not visible.
_COINCIDENT = 1e-9
# Slack (m, rad) on the height and field-of-view tests, for rounding.
_SLACK = 1e-9


def _finite_array(name: str, value, ndim: int, dtype=np.float64) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _number(name: str, v, lo: float | None = None, allow_inf: bool = False) -> float:
    if not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool) or math.isnan(v) \
            or (math.isinf(v) and not allow_inf):
        raise ValueError(f"{name} must be a {'number' if allow_inf else 'finite number'}, got {v!r}")
    v = float(v)
    if lo is not None and v < lo:
        raise ValueError(f"{name} must be >= {lo}, got {v!r}")
    return v


def truth_visibility(world: World, points, poses, height: float, *, object_index=None, radius=None,
                     range_min: float = 0.0, range_max: float = math.inf, fov: float = 2.0 * math.pi,
                     angle_min: float = -math.pi, min_tolerance: float = MIN_TOLERANCE,
                     margin: float = TOLERANCE_MARGIN) -> np.ndarray:
    """Whether each point is in the line of sight of each pose (module docstring: the rule).

    Parameters
    ----------
    world : World
        The scene, loaded for ray casting.
    points : (t, 2) float
        Plan positions (m) of the points, e.g. ``scene.truth.points``; placed at z = ``height``.
    poses : (P, 3) float or sequence of (x, y, heading)
        Vehicle poses (m, m, rad); (P, 2) without headings is allowed for a full sweep.
    height : float
        Sensor height (m), the one the scans are taken at
        (:meth:`gradedge.sim.LadarConfig.height_for`, ``scan.meta["sensor_height"]``).
    object_index : (t,) int or None
        Object of each point (``scene.truth.object_index``), for the height test;
        None or -1 skips it.
    radius : (t,) float or None
        Each point's radius (m, ``scene.truth.radius``: a post's), 0 if None.
    range_min, range_max : float
        The ladar's range limits (m); ``range_max`` may be inf.
    fov, angle_min : float
        Field of view (rad, in (0, 2π]) and the bearing of its start relative to the
        heading (rad); the default is a full sweep.
    min_tolerance, margin : float
        Tolerance (m) ``max(min_tolerance, radius + margin)``: how far short of the
        point the line-of-sight ray stops.

    Returns
    -------
    (t, P) bool
        ``[i, k]``: point i is visible from pose k.  All (point, pose) rays are cast
        in one (chunked) ``rayTestBatch``; deterministic.
    """
    if not isinstance(world, World):
        raise ValueError(f"world must be a sim.World, got {type(world).__name__}")
    pts = _finite_array("points", points, 2)
    if pts.shape[1] != 2:
        raise ValueError(f"points must be (t, 2) plan positions (m), got shape {pts.shape}")
    q = _finite_array("poses", poses, 2) if len(poses) else np.empty((0, 3))
    if q.shape[1] not in (2, 3):
        raise ValueError(f"poses must be (P, 3) (x, y, heading) or (P, 2), got shape {q.shape}")
    h = _number("height", height)
    t, P = pts.shape[0], q.shape[0]
    rad = np.zeros(t) if radius is None else _finite_array("radius", radius, 1)
    if rad.shape != (t,) or np.any(rad < 0):
        raise ValueError(f"radius must be (t,) = ({t},) and >= 0, got shape {rad.shape}")
    r_lo = _number("range_min", range_min, lo=0.0)
    r_hi = _number("range_max", range_max, allow_inf=True)
    if not r_hi > r_lo:
        raise ValueError(f"range_max must be > range_min ({r_lo}), got {r_hi!r}")
    fov = _number("fov", fov)
    if not 0.0 < fov <= 2.0 * math.pi + 1e-12:
        raise ValueError(f"fov must be in (0, 2π], got {fov!r}")
    angle_min = _number("angle_min", angle_min)
    tol0, marg = _number("min_tolerance", min_tolerance, lo=0.0), _number("margin", margin, lo=0.0)
    full = fov >= 2.0 * math.pi - 1e-12
    if not full and q.shape[1] != 3:
        raise ValueError("poses need headings (P, 3) for a partial field of view")

    dx = pts[:, 0, None] - q[None, :, 0]  # (t, P)
    dy = pts[:, 1, None] - q[None, :, 1]
    d = np.hypot(dx, dy)
    seen = d - rad[:, None]  # the range a beam would measure: a post's surface, not its centre
    ok = (d > _COINCIDENT) & (seen >= r_lo) & (seen <= r_hi)
    if object_index is not None:
        obj = _finite_array("object_index", object_index, 1, dtype=np.int64) if len(object_index) else \
            np.empty(0, dtype=np.int64)
        n_obj = len(world.scene.objects)
        if obj.shape != (t,) or np.any((obj < -1) | (obj >= n_obj)):
            raise ValueError(f"object_index must be (t,) = ({t},) indices into the scene's {n_obj} objects or -1")
        z = np.array([o.bounds[:, 2] for o in world.scene.objects]).reshape(-1, 2)
        reaches = np.append((z[:, 0] - _SLACK <= h) & (h <= z[:, 1] + _SLACK), True)  # index -1: no test
        ok &= reaches[obj][:, None]
    if not full:
        bearing = np.arctan2(dy, dx) - q[None, :, 2]
        ok &= np.remainder(bearing - angle_min, 2.0 * math.pi) <= fov + _SLACK

    tol = np.maximum(tol0, rad + marg)[:, None]  # (t, 1)
    length = d - tol
    cast = ok & (length > 0.0)  # a point within tol of the sensor has no room for an occluder
    i, k = np.nonzero(cast)  # point-major order
    vis = ok.copy()
    if i.size:
        starts = np.empty((i.size, 3))
        starts[:, 0], starts[:, 1], starts[:, 2] = q[k, 0], q[k, 1], h
        scale = (length[i, k] / d[i, k])
        ends = starts.copy()
        ends[:, 0] += dx[i, k] * scale
        ends[:, 1] += dy[i, k] * scale
        hits = world.cast_segments(starts, ends)
        vis[i, k] = ~((hits.object_id >= 0) & (hits.distance < length[i, k]))
    return vis


def scene_truth_visibility(scene, world: World | None = None, *, ladar=None, poses=None,
                           min_tolerance: float = MIN_TOLERANCE, margin: float = TOLERANCE_MARGIN) -> np.ndarray:
    """(t, P) bool: which of ``scene.truth``'s t points each pose sees (:func:`truth_visibility`).

    Parameters
    ----------
    scene : gradedge.scenes.Scene
    world : World or None
        A world of ``scene``; None opens one and closes it after.
    ladar : gradedge.sim.Ladar, gradedge.sim.LadarConfig, dict or None
        The ladar the scans are taken with (None: ``LadarConfig()``): its height
        (:meth:`~gradedge.sim.LadarConfig.height_for` the scene — the same height the scans
        use), range limits and field of view.
    poses : (P, 3) float or None
        Vehicle poses (x, y, heading) (m, m, rad); None: ``scene.poses``.
    min_tolerance, margin : float
        As in :func:`truth_visibility`.
    """
    # gradedge.sim.ladar imports gradedge.sim.world too; keep this module light
    from gradedge.sim.ladar import Ladar, LadarConfig

    if ladar is None:
        config = LadarConfig()
    elif isinstance(ladar, Ladar):
        config = ladar.config
    elif isinstance(ladar, LadarConfig):
        config = ladar
    elif isinstance(ladar, dict):
        config = LadarConfig.from_dict(ladar)
    else:
        raise ValueError(f"ladar must be a sim.Ladar, sim.LadarConfig, dict or None, got {type(ladar).__name__}")
    if world is not None and (not isinstance(world, World) or world.scene.name != scene.name
                              or len(world.scene.objects) != len(scene.objects)):
        raise ValueError(f"world must be a sim.World of scene {scene.name!r}")
    poses = scene.poses if poses is None else poses
    T = scene.truth
    kw = dict(object_index=T.object_index, radius=T.radius, range_min=config.range_min,
              range_max=config.range_max, fov=config.fov, angle_min=config.angle_min,
              min_tolerance=min_tolerance, margin=margin)
    height = config.height_for(scene)
    if world is not None:
        return truth_visibility(world, T.points, poses, height, **kw)
    with World(scene) as w:
        return truth_visibility(w, T.points, poses, height, **kw)


def scan_visibility(world: World, scans, poses, config=None, *, min_tolerance: float = MIN_TOLERANCE,
                    margin: float = TOLERANCE_MARGIN) -> list:
    """Per scan, ``(P, n)`` bool: which of its samples' places each pose of ``poses`` sees.

    The per-feature repeatability protocol counts a feature of scan i against pose j
    only where pose j could see its place (:mod:`gradedge.experiments.scoring.protocol`).  Each
    valid sample's place — where its beam hit (``scan.true_range``) when the scan has the
    simulator's truth, else its measured point — is tested from every pose by :func:`truth_visibility`
    (line of sight stopping ``min_tolerance`` short, range limits and field of view of
    ``config``, a :class:`gradedge.sim.LadarConfig` or None for the default); a scan's own pose
    sees its valid samples by definition (it measured them), and an invalid sample
    is visible from nowhere.

    ``scans[i]`` is a :class:`gradedge.Scan` of ``world``'s scene taken from ``poses[i]``, at the height
    ``scan.meta["sensor_height"]`` (or ``config.height_for(scene)``).
    """
    from gradedge.sim.ladar import LadarConfig

    config = LadarConfig() if config is None else config
    q = np.asarray(poses, dtype=np.float64)
    out = []
    for i, scan in enumerate(scans):
        vis = np.zeros((len(q), len(scan)), dtype=bool)
        pts = scan.points()
        if scan.true_range is not None:
            # the place the beam hit, not the measured point: a mixed pixel's or a noisy
            # sample's point can float off the surface (in free space beside a jump, 1 m
            # from the edge it belongs to), and seen from there the other pose's view of
            # that surface would be judged wrongly
            true = scan.points(np.where(np.isfinite(scan.true_range), scan.true_range, np.nan))
            pts = np.where(np.all(np.isfinite(true), axis=1)[:, None], true, pts)
        ok = scan.valid & np.all(np.isfinite(pts), axis=1)
        if ok.any():
            height = float(scan.meta.get("sensor_height", config.height_for(world.scene)))
            seen = truth_visibility(world, pts[ok], q, height, range_min=config.range_min, range_max=config.range_max,
                                    fov=config.fov, angle_min=config.angle_min, min_tolerance=min_tolerance,
                                    margin=margin)
            vis[:, ok] = seen.T
        if i < len(q):
            vis[i] = scan.valid
        out.append(vis)
    return out
