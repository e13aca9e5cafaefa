"""A simulated twin of a real laser log, and the sim-to-real gap measured against a real-vs-real floor.

* :mod:`.logscans` reads a posed log into arrays and splits it into halves;
* :mod:`.map` builds the map from one half (an occupancy grid carved by the beams'
  free space, wall quads on the local line of each occupied cell) and writes it as a
  mesh scene with a sensor preset;
* :mod:`.fit` fits the range-noise and dropout models on the same half;
* :mod:`.gap` casts the twin at the held-out scans' poses and measures the gap;
* :mod:`.detectors` compares the detectors' features and protocol scores sim vs real.

``gradedge twin LOG --out DIR`` (:mod:`gradedge.experiments.cli.cmd_twin`) runs them all.
"""
