"""Build of the optional compiled extensions; everything else is in pyproject.toml.

* ``gradedge._kernel``: the on-line kernel of the gradient and planar detectors;
* ``experiments._assoc``: the counts-only association greedy of
  ``experiments.association.repeat_counts`` (the chance baseline's inner loop).

Both are optional: without a working C compiler the install still succeeds and the
pure-Python code runs (``gradedge.KERNEL == "python"``,
``experiments.association.KERNEL == "python"``).
The flags keep the C arithmetic that of Python floats: no fused multiply-add
(``-ffp-contract=off``) and no ``-ffast-math``, so the kernel's events and traces (and the
association's distances) are bit-identical to the Python reference.
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    flags = ["/O2", "/fp:precise"]
else:
    flags = ["-O3", "-ffp-contract=off", "-fno-math-errno", "-std=c99"]

setup(ext_modules=[
    Extension("gradedge._kernel", ["gradedge/_kernel.c"], extra_compile_args=flags, optional=True),
    Extension("experiments._assoc", ["experiments/_assoc.c"], extra_compile_args=flags, optional=True),
])
