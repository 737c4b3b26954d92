"""The compiled part of the pymunk engine: ``drive.c``, built by cffi as ``coopt.envs.rem2d._drive``.

Why it exists: at the default 30 solver iterations an 8-module Chipmunk step
takes about 7.5 us on a quiet machine, and the Python loop around it (read the
angles, set every motor's rate, step, read the root's x) cost about 4 us more. ``drive.c`` runs that loop, one check interval per
call, with the same floating-point operations in the same order, so every
fitness is unchanged (``tests/test_rem2d.py`` compares it with the Python loop
to the last bit).

Building: ``pip install`` of coopt builds it (``setup.py`` names
:func:`ffibuilder`; ``make`` runs that install, which puts the module next to
this file). In another checkout of the repository, build it in place with
``python setup.py build_ext --inplace``. There is no slow fallback: a missing
module, or one compiled from other sources than those beside it, stops the
import of :mod:`.world` (so of the rem2d problem, either engine) with the
command to run (:func:`load`).

This file is also executed on its own by cffi at build time, so it imports
nothing from coopt.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
MODULE = "coopt.envs.rem2d._drive"
SOURCES = ("drive.h", "drive.c")
# No FMA contraction: a fused multiply-add rounds once where Python rounds twice.
COMPILE_ARGS = ["-O2", "-ffp-contract=off", "-fno-fast-math"]
BUILD_COMMAND = "python setup.py build_ext --inplace (in the repository; make does it on set-up)"


def source_digest() -> str:
    """SHA-256 of ``drive.h`` and ``drive.c``: compiled into the module, compared by :func:`load`."""
    digest = hashlib.sha256()
    for name in SOURCES:
        digest.update((HERE / name).read_bytes())
    return digest.hexdigest()


def ffibuilder():
    """cffi's builder of the module (API mode), for ``setup.py``'s ``cffi_modules``."""
    from cffi import FFI

    builder = FFI()
    builder.cdef((HERE / "drive.h").read_text())
    relative = HERE.relative_to(Path.cwd())  # setuptools takes source paths relative to setup.py's folder
    builder.set_source(
        MODULE,
        '#include "drive.h"',
        sources=[str(relative / "drive.c")],
        include_dirs=[str(relative)],
        define_macros=[("REM2D_DRIVE_DIGEST", f'"{source_digest()}"')],
        extra_compile_args=COMPILE_ARGS,
    )
    return builder


def load():
    """``(ffi, lib)`` of the compiled module; ImportError with :data:`BUILD_COMMAND` if it is missing or stale."""
    try:
        module = importlib.import_module(MODULE)
    except ImportError as error:
        raise ImportError(f"{MODULE} (rem2d's compiled episode loop) is not built: run {BUILD_COMMAND}") from error
    if module.ffi.string(module.lib.rem2d_drive_digest()).decode() != source_digest():
        raise ImportError(
            f"{MODULE} was compiled from other sources than envs/rem2d/drive.h and drive.c: rebuild it: run {BUILD_COMMAND}"
        )
    return module.ffi, module.lib
