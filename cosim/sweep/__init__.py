"""Parameter and Monte Carlo sweeps through the co-simulation master (docs/sweeps.md).

    spec.py       the sweep file (TOML): what varies, how it is drawn, checked before anything runs
    sampling.py   distributions and the case table (Monte Carlo or Latin hypercube, grids of value lists)
    plan.py       the sweep file bound to its system files: targets resolved, FMUs built once, case files
    execution.py  the cases on a Dask cluster (local processes or an existing scheduler)
    results.py    one record per case: the journal, cases.csv and cases.parquet
"""
