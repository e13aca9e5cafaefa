"""How a run is scored: features placed on a scan, their association across the
poses of a window, the chance baseline, truth matching and the metrics.

Pure numpy/scipy: no simulator, no files (but the features table), no figures.
"""
