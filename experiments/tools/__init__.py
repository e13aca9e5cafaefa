"""Commands built on the runs: ``compare`` (every detector on one source),
``check`` (a run against a golden file) and ``sweep`` (a search over config keys).
"""
