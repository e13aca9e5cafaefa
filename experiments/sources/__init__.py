"""Where scans come from: a simulated scene, the windows of a real log, the
log run's settings and single scans saved to ``.npz``.
"""
