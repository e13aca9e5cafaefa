"""The detector and the repeatability experiment on real scans (issue 5), by job.

* :mod:`experiments.real.config` — read options (range noise, leniency, topics),
  window settings and the run's TOML (:class:`LogRunConfig`).
* :mod:`experiments.real.windows` — which scans of a trajectory form a window.
* :mod:`experiments.real.detection` — :func:`detect_log`, the detector over every scan.
* :mod:`experiments.real.repeatability` — :func:`run_log_repeatability`, windows
  scored by the simulated run's pipeline (:mod:`experiments.scoring`).
* :mod:`experiments.real.output` — files, figures and the terminal summary.

Everything streams a log or bag scan by scan through :func:`gradedge.io.open_scans`.
"""

from gradedge.experiments.real.config import AUTO, LogRunConfig, ReadOptions, WindowConfig, load_log_config
from gradedge.experiments.real.detection import EVENT_COLUMNS, LogDetection, detect_log, write_log_detection
from gradedge.experiments.real.output import summary, window_rows, write_log_repeatability
from gradedge.experiments.real.repeatability import LogRepeatabilityResult, run_log_repeatability
from gradedge.experiments.real.windows import choose_windows
from gradedge.experiments.scoring import COUNT_KEYS

__all__ = [
    "AUTO", "ReadOptions", "WindowConfig", "LogRunConfig", "load_log_config", "choose_windows",
    "LogDetection", "detect_log", "write_log_detection", "EVENT_COLUMNS",
    "LogRepeatabilityResult", "run_log_repeatability", "write_log_repeatability", "window_rows", "summary",
    "COUNT_KEYS",
]
