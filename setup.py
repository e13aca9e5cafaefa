"""Build of the optional compiled kernel (gradedge._kernel); everything else is in pyproject.toml.

The extension is optional: without a working C compiler the install still succeeds
and gradedge runs its pure-Python detectors (``gradedge.KERNEL == "python"``).
The flags keep the C arithmetic that of Python floats: no fused multiply-add
(``-ffp-contract=off``) and no ``-ffast-math``, so the kernel's events and traces are
bit-identical to the Python reference.
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    flags = ["/O2", "/fp:precise"]
else:
    flags = ["-O3", "-ffp-contract=off", "-fno-math-errno", "-std=c99"]

setup(ext_modules=[Extension("gradedge._kernel", ["gradedge/_kernel.c"], extra_compile_args=flags, optional=True)])
