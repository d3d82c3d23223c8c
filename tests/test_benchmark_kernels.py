"""The benchmarks' pinned CPU kernels (benchmarks/pinned_kernels.py)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import pinned_kernels  # noqa: E402

X86 = platform.machine().lower() in ("x86_64", "amd64")


def test_pin_sets_both_choices_and_keeps_the_callers():
    environ = {}
    assert pinned_kernels.pin(environ, avx2=True) == environ
    assert environ == {"OPENBLAS_CORETYPE": "Haswell",
                       "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    environ = {"OPENBLAS_CORETYPE": "SkylakeX"}
    assert pinned_kernels.pin(environ, avx2=True) == {
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    assert environ["OPENBLAS_CORETYPE"] == "SkylakeX"


def test_nothing_is_pinned_without_avx2():
    environ = {}
    assert pinned_kernels.pin(environ, avx2=False) == {} and environ == {}


@pytest.mark.skipif(not X86, reason="AVX2 is an x86-64 feature")
def test_avx2_is_read_from_the_cpu_flags(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx fma avx2 bmi2\n")
    assert pinned_kernels.has_avx2(cpuinfo)
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu sse2 avx\n")
    assert not pinned_kernels.has_avx2(cpuinfo)
    assert not pinned_kernels.has_avx2(tmp_path / "missing")


def _kernels_of_a_benchmark_process(**environ) -> str:
    """What a fresh process reports after importing the benchmarks' first module and numpy."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(environ, PYTHONPATH=str(BENCHMARKS))
    code = "import one_blas_thread, numpy, scipy.linalg, pinned_kernels; print(pinned_kernels.kernels())"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


@pytest.mark.skipif(not (X86 and pinned_kernels.has_avx2()), reason="needs an AVX2 machine")
def test_a_benchmark_process_runs_the_pinned_kernels_and_a_callers_choice_wins():
    pinned = _kernels_of_a_benchmark_process()
    assert pinned.startswith("OpenBLAS Haswell,") and "X86_V4" not in pinned, pinned
    # OpenBLAS honours the variable (here a narrower core than the machine's), and the
    # caller's value is kept
    chosen = _kernels_of_a_benchmark_process(OPENBLAS_CORETYPE="Sandybridge")
    assert chosen.startswith("OpenBLAS Sandybridge,"), chosen


@pytest.mark.skipif(not (X86 and pinned_kernels.has_avx2()), reason="needs an AVX2 machine")
def test_the_test_session_runs_on_the_pinned_kernels():
    # tests/conftest.py pins them before numpy loads, for this process and the nodes it starts
    import numpy  # noqa: F401  (loaded, so its dispatch and OpenBLAS report what they run)
    import scipy.linalg  # noqa: F401

    pinned = {"OPENBLAS_CORETYPE": pinned_kernels.OPENBLAS_CORE,
              "NPY_DISABLE_CPU_FEATURES": pinned_kernels.NUMPY_TARGETS_ABOVE_AVX2}
    assert set(pinned) <= set(os.environ), "conftest.py pinned nothing"
    if any(os.environ[name] != value for name, value in pinned.items()):
        pytest.skip("the caller chose other kernels")  # a caller's choice wins
    running = pinned_kernels.kernels()
    assert running.startswith("OpenBLAS Haswell,") and "X86_V4" not in running, running
