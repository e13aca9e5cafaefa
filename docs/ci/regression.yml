# A CI job that fails when a change makes the detector worse: each step runs the
# experiment a golden file records and checks its metrics (exit 1 on a regression,
# 2 on an error).  Copy to .github/workflows/ (GitHub Actions) or translate the
# run: lines to your CI; tests/integration/test_ci_doc.py runs every gradedge line.
name: regression
on: [push, pull_request]
jobs:
  regression:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - run: python -m pip install '.[experiments]'
      - run: gradedge check --golden experiments/golden/paper_outdoor.toml --quiet
      - run: gradedge check --golden experiments/golden/built_up.toml --quiet
