"""Test-wide settings (the package itself is imported as installed: `pip install -e ".[dev]"`).

BLAS is held to one thread: the models here are small (tens of states), and threads fighting over small
matrices made the NMPC step ten times slower on a 2-core machine (docs/nmpc.md).
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
