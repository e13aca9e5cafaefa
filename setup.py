"""Build of the optional compiled extensions; everything else is in pyproject.toml.

* ``gradedge._kernel``: the on-line kernel of the gradient, unscented and planar detectors,
  one extension from :data:`KERNEL_SOURCES` (split by idea; ``gradedge/_kernel.h`` says
  which file holds what);
* ``gradedge.experiments.scoring._assoc``: the association's search, counts and groups, of
  ``gradedge.experiments.scoring.association`` (the chance baseline's inner loop), one
  extension from :data:`ASSOC_SOURCES` (``experiments/scoring/_assoc.h`` says which file
  holds what);
* ``gradedge.experiments.scoring._protocol``: the per-feature protocol's neighbour lists,
  suppression and matching of ``gradedge.experiments.scoring.protocol`` (its chance
  draws' inner loop), one extension from :data:`PROTOCOL_SOURCES`
  (``experiments/scoring/_protocol.h`` says which file holds what);
* ``gradedge.sim._embree_hits``: the embree ray casting backend's float64 re-intersection
  of the triangles Embree picked, of ``gradedge.sim.embree_backend``, from
  :data:`EMBREE_SOURCES`.

All are optional: without a working C compiler the install still succeeds and the
pure-Python code runs (``gradedge.KERNEL == "python"``,
``gradedge.experiments.scoring.association.KERNEL == "python"``,
``gradedge.experiments.scoring.protocol.KERNEL == "python"``,
``gradedge.sim.embree_backend.KERNEL == "python"``).
The flags keep the C arithmetic that of Python floats: no fused multiply-add
(``-ffp-contract=off``), none of ``-ffast-math``'s reassociation, reciprocals or
finite-only assumptions (also if the environment's CFLAGS ask for them; the source
refuses to compile under them), so the kernel's events and traces (and the
association's and the protocol's distances, the embree backend's hits) are bit-identical
to the Python reference.
``-fno-math-errno`` changes no value.

On x86-64 the association is built with ``-mpopcnt`` (its bitset searches count bits;
about 10 % faster on fr079's chance draws than the portable count), unless
``GRADEDGE_NO_POPCNT=1``.  It checks the CPU when imported: on one without the
instruction the import fails and the Python path runs, until rebuilt with that
variable set.
"""

import os
import platform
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



def _x86_64_target() -> bool:
    """Whether the extension is compiled for x86-64 only: the build machine is one, and
    no cross or multi-architecture build (macOS's ARCHFLAGS, a cross build's
    _PYTHON_HOST_PLATFORM) asks for another, where -mpopcnt would fail the compile
    and the optional extension would silently be missing."""
    if sys.platform == "win32" or platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    archs = os.environ.get("ARCHFLAGS", "").replace("-arch", " ").split()
    host = os.environ.get("_PYTHON_HOST_PLATFORM", "")
    return all(a == "x86_64" for a in archs) and (not host or host.endswith("x86_64"))


#: The sources of gradedge._kernel (the Makefile's install stamp lists them too) and the
#: header they share (a change to it rebuilds them all).
KERNEL_SOURCES = ["gradedge/_kernel.c", "gradedge/_kernel_gradient.c", "gradedge/_kernel_unscented.c",
                  "gradedge/_kernel_eigen3.c", "gradedge/_kernel_eigen3_ql.c", "gradedge/_kernel_planar.c",
                  "gradedge/_kernel_block.c", "gradedge/_kernel_sample.c"]
KERNEL_HEADERS = ["gradedge/_kernel.h"]

assoc_flags = list(flags)
if _x86_64_target() and os.environ.get("GRADEDGE_NO_POPCNT", "") != "1":
    assoc_flags.append("-mpopcnt")

#: The association's C sources, one extension, and their shared declarations.
ASSOC_SOURCES = ["experiments/scoring/_assoc_order.c", "experiments/scoring/_assoc_search.c",
                 "experiments/scoring/_assoc_core.c", "experiments/scoring/_assoc_module.c"]
ASSOC_HEADERS = ["experiments/scoring/_assoc.h"]

#: The protocol's C sources, one extension, and their shared declarations.
PROTOCOL_SOURCES = ["experiments/scoring/_protocol_core.c", "experiments/scoring/_protocol_grid.c",
                    "experiments/scoring/_protocol_module.c"]
PROTOCOL_HEADERS = ["experiments/scoring/_protocol.h"]

#: The embree backend's float64 re-intersection (gradedge.sim.embree_backend), one file.
EMBREE_SOURCES = ["sim/_embree_hits.c"]

#: The extensions build side by side, one per core (distutils' parallel build_ext: an
#: optional one that fails is still skipped on its own): the install is on the path of
#: every fresh clone's ``make test``.
BUILD_JOBS = max(1, min(4, os.cpu_count() or 1))

setup(options={"build_ext": {"parallel": BUILD_JOBS}}, ext_modules=[
    Extension("gradedge._kernel", KERNEL_SOURCES, depends=KERNEL_HEADERS, extra_compile_args=flags,
              extra_link_args=link, optional=True),
    Extension("gradedge.experiments.scoring._assoc", ASSOC_SOURCES, depends=ASSOC_HEADERS,
              extra_compile_args=assoc_flags, extra_link_args=link, optional=True),
    Extension("gradedge.experiments.scoring._protocol", PROTOCOL_SOURCES, depends=PROTOCOL_HEADERS,
              extra_compile_args=flags, extra_link_args=link, optional=True),
    Extension("gradedge.sim._embree_hits", EMBREE_SOURCES, extra_compile_args=flags, extra_link_args=link,
              optional=True),
])
