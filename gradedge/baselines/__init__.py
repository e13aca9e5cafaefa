"""The detectors users would pick instead of the gradient detector (issue 6).

Four baselines, each a :class:`gradedge.Detector`
(``(angle_increment, gate=..., range_min=..., range_max=..., **params)``; ``update``,
``feed``, ``run``), with the same bad-input behaviour as the core detector: REP 117
values, out-of-range samples and bad variances never raise and give ``gap`` /
``resume`` events; bad construction raises ``ValueError`` naming the parameter.
One module per detector; what they share is in :mod:`gradedge.baselines.common`.

========================  ============  ==========  =================  ===========================================
class                     name          on-line?    module             feature
========================  ============  ==========  =================  ===========================================
RangeJumpDetector         range_jump    yes         ``range_jump``     ``|r(k+1) − r(k)|`` above a threshold
BreakpointDetector        breakpoint    yes         ``breakpoint``     Borges & Aldon (2004) adaptive breakpoint
CurvatureDetector         curvature     no          ``loam``           LOAM (Zhang & Singh 2014) sharp points
SplitMergeDetector        split_merge   no          ``split_merge``    laser_line_extraction split-and-merge
========================  ============  ==========  =================  ===========================================

(The curvature module is ``loam``, not ``curvature``: the package's name
``curvature`` is the function :func:`curvature`, and a submodule of the same name
would make ``gradedge.baselines.curvature`` mean two things.)

Common conventions
------------------
* Sample ``k`` is at bearing ``k·γ`` (γ = ``angle_increment``); only relative bearings
  matter, so ``angle_min`` is not needed.  Points are ``X_k = r_k (cos kγ, sin kγ)``.
* Validity is the core's (REP 117, ``[range_min, range_max]``, variance finite and
  > 0).  Features only fall on valid samples; nothing is computed across an invalid
  sample except where a baseline's reference says so (split-and-merge, whose
  reference implementation drops invalid points and lets ``max_line_gap`` decide).
* ``gate`` is the threshold on each detector's own statistic ``D`` (documented per
  class; it is *not* the χ² gate of the gradient detector).  A feature's kind says
  what the test found (:data:`~gradedge.events.FEATURE_KINDS`): ``jump`` for
  ``range_jump`` and ``breakpoint`` (a break between two consecutive samples),
  ``corner`` for ``curvature`` (a sharp point: the near side of a jump is one too) and
  for the meeting point of two ``split_merge`` lines, ``line_end`` for its other line
  ends.
* Traces of :class:`~gradedge.events.DetectionResult`: the on-line baselines fill
  ``D``, ``lower``/``upper`` (the range interval on ray k+1 that would not be a
  feature), ``d_minus = d_plus`` (the range the test is centred on) and ``phase`` = 2
  where the test was applied; ``s_minus``/``s_plus`` are NaN (no innovation
  variance).  The whole-scan baselines have no per-sample gate: ``phase`` is 0
  everywhere, ``D`` holds the per-sample statistic where one exists (curvature) or
  the feature's ``D`` (split-and-merge corners), everything else is NaN.
* Whole-scan baselines (:class:`ScanDetector`; ``whole_scan = True``, the attribute
  the harness asks) buffer the stream: ``update`` and ``feed`` return the
  ``gap``/``resume`` events at once, as the core does, and
  :meth:`ScanDetector.end_scan` runs the detector over the buffered scan, returns its
  :class:`DetectionResult` and starts the next scan.  ``run`` is ``reset`` + ``feed``
  + ``end_scan``.  Their feature events describe a point, not a break between two
  samples: ``last_index = next_index = index``.

References
----------
* G. A. Borges and M.-J. Aldon, "Line extraction in 2D range images for mobile
  robotics", J. Intelligent and Robotic Systems 40(3), 267–297, 2004 (Sect. 3.1, the
  adaptive breakpoint detector).
* J. Zhang and S. Singh, "LOAM: Lidar Odometry and Mapping in Real-time", RSS 2014
  (Sect. V-A, Eq. 1), and its public ``scanRegistration`` code (loam_velodyne);
  T. Shan and B. Englot, "LeGO-LOAM", IROS 2018, for the range-difference occlusion
  test.
* M. Gallant, ``laser_line_extraction`` ROS package (github.com/kam3k/
  laser_line_extraction), and S. T. Pfister, S. I. Roumeliotis and J. W. Burdick,
  "Weighted line fitting algorithms for mobile robot map building and efficient data
  representation", ICRA 2003, for its line fit and covariance.
"""

from __future__ import annotations

from gradedge.baselines.breakpoint import BreakpointDetector
from gradedge.baselines.common import ScanDetector
from gradedge.baselines.loam import CurvatureDetector, curvature
from gradedge.baselines.range_jump import RangeJumpDetector
from gradedge.baselines.split_merge import Line, SplitMergeDetector, fit_line, split_and_merge
from gradedge.stream import Detector

__all__ = [
    "RangeJumpDetector", "BreakpointDetector", "CurvatureDetector", "SplitMergeDetector",
    "ScanDetector", "Line", "curvature", "split_and_merge", "fit_line", "BASELINES",
]

#: Baseline classes by registry name, to merge into :data:`gradedge.DETECTORS`.
BASELINES: dict[str, type[Detector]] = {
    cls.name: cls for cls in (RangeJumpDetector, BreakpointDetector, CurvatureDetector, SplitMergeDetector)
}
