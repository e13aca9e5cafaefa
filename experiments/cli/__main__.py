"""``python -m gradedge.experiments.cli``: the ``gradedge`` program."""

import sys

from gradedge.experiments.cli import main

sys.exit(main())
