"""Pinned by the benchmarks (:func:`pin`, called by :mod:`one_blas_thread`) and by the test
session (``tests/conftest.py``) before numpy loads: the same floating-point kernels on every
x86-64 machine that has AVX2.

Learning runs are chaotic in small numerical differences (docs/BENCHMARKS.md), and machines
round differently where the libraries pick kernels by CPU: OpenBLAS (a DYNAMIC_ARCH build in
numpy's and scipy's wheels) takes the widest kernels the CPU has, and numpy dispatches its loops
(exp, sums, products) to the widest SIMD target. The same code then gives other tables on
another machine, member by member: with feedback, family member 1000 ends at 0.156 mm and 1009
at 0.419 mm in the docs' table of core ``fa1668f9403d`` (measured on another machine), and at
0.104 and 12.7 mm on an AMD EPYC with AVX2 and no AVX-512 (which library made the difference
there was not measured). Pinned here: OpenBLAS's ``Haswell`` kernels (AVX2 and FMA)
and numpy without its AVX-512 targets, the widest kernels every machine with AVX2 runs. A value
the caller set is kept; on a CPU without AVX2 and FMA, or one that is not x86-64, nothing is
pinned.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

#: OpenBLAS core type every machine with AVX2 and FMA can run.
OPENBLAS_CORE = "Haswell"
#: numpy's dispatch targets above AVX2 (``numpy._core._multiarray_umath.__cpu_dispatch__``).
NUMPY_TARGETS_ABOVE_AVX2 = "X86_V4 AVX512_ICL AVX512_SPR"


def has_avx2(cpuinfo: Path = Path("/proc/cpuinfo")) -> bool:
    """True if this is an x86-64 CPU whose flags (Linux ``/proc/cpuinfo``) include AVX2 and FMA.

    Parameters
    ----------
    cpuinfo : Path
        The file to read the ``flags`` line from.

    Returns
    -------
    bool
        False where the file is missing or names no flags.
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        text = cpuinfo.read_text()
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("flags"):
            flags = set(line.split(":", 1)[-1].split())
            return {"avx2", "fma"} <= flags
    return False


def pin(environ=os.environ, avx2: bool | None = None) -> dict:
    """Set the kernel choices in ``environ`` where the caller has not (before numpy loads).

    Parameters
    ----------
    environ : mapping
        The environment to set (``os.environ``).
    avx2 : bool, optional
        Whether the CPU has AVX2 and FMA (:func:`has_avx2` if omitted).

    Returns
    -------
    dict
        The variables this call set (empty if none).
    """
    if not (has_avx2() if avx2 is None else avx2):
        return {}
    wanted = {"OPENBLAS_CORETYPE": OPENBLAS_CORE, "NPY_DISABLE_CPU_FEATURES": NUMPY_TARGETS_ABOVE_AVX2}
    chosen = {name: value for name, value in wanted.items() if name not in environ}
    environ.update(chosen)
    return chosen


def kernels() -> str:
    """What the process runs on: OpenBLAS's core type(s) and numpy's widest SIMD target in use."""
    try:
        import threadpoolctl
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # other numpy layouts: nothing to report
        return "kernels unknown"

    cores = sorted({info.get("architecture") or "?" for info in threadpoolctl.threadpool_info()
                    if info.get("internal_api") == "openblas"})
    disabled = set(os.environ.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split())
    used = [t for t in __cpu_dispatch__ if __cpu_features__.get(t) and t not in disabled]
    return f"OpenBLAS {'/'.join(cores) or 'none'}, numpy SIMD {used[-1] if used else 'baseline'}"

