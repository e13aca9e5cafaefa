"""What a scene may ask for, checked by :mod:`gradedge.scenes.loader` before anything is built.

Each limit is far beyond any scene the harness is meant for and well short of
what makes a load run for minutes, exhaust memory, or hand geometry numbers it
cannot represent; the loader names the key and the limit when one is passed.
"""

from __future__ import annotations

__all__ = ["MAX_EXTENT", "MIN_MAX_EDGE", "MAX_POSES", "MIN_POSE_SPACING", "MAX_OBJECTS", "MAX_OBJECT_TRIANGLES",
           "MAX_SCENE_TRIANGLES", "MAX_FACETS", "MAX_TREES", "MAX_PATH_POINTS"]

#: Largest coordinate or size (m): poses, object positions, path points, every
#: length parameter, the scan height, a scaled mesh's vertices.  The ladar's
#: ``range_max`` is at most 10 km (``gradedge.sim.ladar``), so nothing farther is ever seen;
#: at 10 km float64 still resolves 2e-12 m, while 1e300 m overflows the first
#: squared distance (``inf - inf`` = NaN in the ray casts and the truth).
MAX_EXTENT = 10_000.0

#: Smallest ``[scene] max_edge`` (m).  At 1 mm the edge overshoot Bullet allows
#: (~1e-4 of a triangle's size, ``gradedge.scenes.mesh_blocks``) is 0.1 µm, far below any range
#: noise; smaller steps only multiply triangles (``max_edge = 1e-9`` asked for
#: ~1e19 of them).  The triangle limits below still apply.
MIN_MAX_EDGE = 1e-3

#: Most vehicle poses.  Every pose is a full sweep, an inside check of the world
#: and one more scan in the association across poses, which the chance baseline
#: repeats 200 times.  Measured (2 shared cores, load 1-2, ``benchmarks/scenes.py
#: --poses``; no figures): ``paper_outdoor`` with 50 poses spread over its 12 x 11 m
#: yard runs in 8.8 s; the ``small`` scene with 50 poses all within 3 m of each other
#: (every feature in reach of every pose, the association's worst case) in 5.5 s, with
#: 100 in 10 s.  ``paper_outdoor`` with 100 poses 1.2 m apart is refused after 45 s by
#: the association's search budget (``MAX_CANDIDATES``).  50 keeps runs within seconds;
#: the paper's experiment has 5.
MAX_POSES = 50

#: Least distance between the positions (x, y) of any two poses of a scene (m).  The
#: repeatability experiment asks whether a feature is found again *from another
#: viewpoint*; two poses at one position (whatever their headings) see every occluding
#: edge in the same place and differ only by the range noise, so their features repeat
#: trivially and the scene would score as highly repeatable whatever the detector.  1 cm
#: is below any spacing meant as a viewpoint change (the shipped scenes' poses are 1.1 m
#: or more apart) and above a pose typed twice or rounded onto another.  Refused, not
#: warned about: a warning scrolls past (and ``-q`` and sweeps hide it) while the
#: score it warns about stays in ``metrics.json``.
MIN_POSE_SPACING = 0.01

#: Most objects.  Each is a PyBullet body and a row of every per-object table.
MAX_OBJECTS = 1_000

#: Most triangles of one object after tessellation.  Measured on the 2 shared
#: cores (load 5-6, ``benchmarks/scenes.py``): a 121,000-triangle block loads in
#: 0.06-0.14 s and builds its PyBullet world in 1.2-2.2 s (223 MB resident);
#: 482,000 triangles take 0.7 s and 11-13 s (553 MB).
MAX_OBJECT_TRIANGLES = 500_000

#: Most triangles of a whole scene: 9x ``paper_outdoor`` (116,000); by the
#: figures above ~25 s and ~1 GB to build its world, the most a run should ask.
MAX_SCENE_TRIANGLES = 1_000_000

#: Most facets of a trunk or post.  A 1 m trunk with 4096 facets has 1.5 mm facets,
#: finer than any beam spacing at its range; ``facets = 1e7`` allocated gigabytes.
MAX_FACETS = 4_096

#: Most trunks of a tree cluster.  Placement checks every candidate against every
#: placed trunk (quadratic), and 1000 default trunks are already 2.7 million
#: triangles, beyond the scene limit.
MAX_TREES = 1_000

#: Most points of a wall's path; each segment is a ribbon of its own.
MAX_PATH_POINTS = 10_000
