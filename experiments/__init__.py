"""The evaluation harness: the repeatability experiment, its figures and the ``gradedge`` CLI.

Subpackages, in the order a run goes through them:

* :mod:`~gradedge.experiments.sources` — where scans come from (a simulated scene, a
  log's windows, a saved scan);
* :mod:`~gradedge.experiments.pipeline` — the runs (simulated 2-D, log, 3-D multi-beam);
* :mod:`~gradedge.experiments.scoring` — features, association, chance, truth, metrics;
* :mod:`~gradedge.experiments.viz` — figures, drawn from a finished result;
* :mod:`~gradedge.experiments.tools` — ``compare``, ``check`` and ``sweep``;
* :mod:`~gradedge.experiments.cli` — one module per command.

Beside them: :mod:`~gradedge.experiments.config` (the typed config),
:mod:`~gradedge.experiments.results` (the results folder and its writers) and
:mod:`~gradedge.experiments.cpus`.
"""
