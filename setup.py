"""Build of the optional compiled extensions; everything else is in pyproject.toml.

* ``gradedge._kernel``: the on-line kernel of the gradient, unscented and planar detectors;
* ``experiments._assoc``: the counts-only association greedy of
  ``experiments.association.repeat_counts`` (the chance baseline's inner loop).

Both are optional: without a working C compiler the install still succeeds and the
pure-Python code runs (``gradedge.KERNEL == "python"``,
``experiments.association.KERNEL == "python"``).
The flags keep the C arithmetic that of Python floats: no fused multiply-add
(``-ffp-contract=off``), none of ``-ffast-math``'s reassociation, reciprocals or
finite-only assumptions (also if the environment's CFLAGS ask for them; the source
refuses to compile under them), so the kernel's events and traces (and the
association's distances) are bit-identical to the Python reference.
``-fno-math-errno`` changes no value.
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    flags, link = ["/O2", "/fp:precise"], []
else:
    # After any CFLAGS of the environment: undo value-changing float optimisations.
    flags = ["-O3", "-std=c99", "-fno-fast-math", "-fno-unsafe-math-optimizations", "-fno-finite-math-only",
             "-ffp-contract=off", "-fno-math-errno"]
    # and at link time: -ffast-math there links crtfastmath, which flushes subnormals
    # to zero in the whole process
    link = ["-fno-fast-math", "-fno-unsafe-math-optimizations"]

setup(ext_modules=[
    Extension("gradedge._kernel", ["gradedge/_kernel.c"], extra_compile_args=flags, extra_link_args=link,
              optional=True),
    Extension("gradedge.experiments._assoc", ["experiments/_assoc.c"], extra_compile_args=flags, extra_link_args=link,
              optional=True),
])
