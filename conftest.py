"""Makes the project's top-level packages importable when pytest runs from a checkout without install.

BLAS is held to one thread: the models here are small (tens of states), and threads fighting over small
matrices made the NMPC step ten times slower on a 2-core machine (docs/nmpc.md).
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
