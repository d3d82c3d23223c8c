"""Imported first by the benchmarks: one BLAS thread per process, set before numpy loads.

On the 2-core machines the benchmarks run on, BLAS threads only contend with each other and
with the benchmark's own worker processes; timings are compared in one thread. A value the
caller set in the environment is kept. It also pins the CPU kernels of OpenBLAS and numpy
(:mod:`pinned_kernels`), so that tables measured on different machines can be compared.
"""

import os

import pinned_kernels

pinned_kernels.pin()  # before numpy loads

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
