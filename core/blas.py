"""One BLAS thread for every flexsat process: the command line, the FMUs and the benchmarks.

The models are small (tens of states); BLAS threads fighting over small matrices on a 2-core machine made the
NMPC step ten times slower (docs/nmpc.md), and the timings in docs/ are measured with one thread. So

    pin_blas_threads()

sets OPENBLAS_NUM_THREADS, OMP_NUM_THREADS and MKL_NUM_THREADS to BLAS_THREADS for libraries not loaded yet
(the `flexsat` command calls it before numpy is imported), and, if a BLAS is already loaded (an FMU in a host
that imported numpy, a benchmark), limits it at run time with threadpoolctl; torch's intra-op pool too, when
torch is loaded (the NARX FMU imports it before its slave starts). Returns the thread counts of the
loaded BLAS libraries after the call (empty when none was loaded, or when threadpoolctl, a dependency, is
missing: then a line on stderr says so).
"""
from __future__ import annotations

import os
import sys

BLAS_THREADS = 1
ENVIRONMENT = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pin_blas_threads(threads: int = BLAS_THREADS) -> list[int]:
    for variable in ENVIRONMENT:
        os.environ[variable] = str(threads)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
    if "numpy" not in sys.modules:          # no BLAS loaded yet: the environment is read when it is
        return []
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:                     # a dependency (pyproject.toml); say so rather than fail the command
        print("flexsat: threadpoolctl is not installed, BLAS threads are not limited (pip install threadpoolctl)",
              file=sys.stderr)
        return []
    threadpool_limits(limits=threads, user_api="blas")
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
