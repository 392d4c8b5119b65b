"""C FMUs (no Python at run time): FMI 2.0 scaffold, models and the builder (fmus/c/build.py)."""
