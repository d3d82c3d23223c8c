"""Imported first by the benchmarks: one BLAS thread per process, set before numpy loads.

On the 2-core machines the benchmarks run on, BLAS threads only contend with each other and
with the benchmark's own worker processes; timings are compared in one thread. A value the
caller set in the environment is kept.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
