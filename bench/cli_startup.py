"""Start-up cost of the command line against a bare interpreter importing numpy, measured in the same run.

    python bench/cli_startup.py [--repeat 7]

Each command runs in a fresh interpreter (this Python, `-m flexsat ...`); its cost is the CPU time (user +
system) of the child process, read from `resource.getrusage(RUSAGE_CHILDREN)`, so other load on a shared machine
does not enter; the median of `--repeat` runs. Printed: the baseline `python -c "import numpy"`, each command's
time, and the ratio command / baseline (aim: at most 4, docs/cosim.md). Also the heavy libraries the command
imported (torch, exudyn, matplotlib, fmpy, pythonfmu, scipy, cvxpy): `flexsat --help` should import none.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys

HEAVY = ("torch", "exudyn", "matplotlib", "fmpy", "pythonfmu", "scipy", "cvxpy")
COMMANDS = {
    'python -c "import numpy"': ["-c", "import numpy"],
    "flexsat --help": ["-m", "flexsat", "--help"],
    "flexsat run --help": ["-m", "flexsat", "run", "--help"],
}


def child_cpu(args: list[str]) -> float:
    """CPU seconds (user + system) of one child interpreter running `args`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL, env=os.environ)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def heavy_imports(args: list[str]) -> list[str]:
    """The HEAVY libraries imported by `flexsat ARGS` (run in-process in a child, SystemExit caught)."""
    code = ("import sys, runpy\nsys.argv = ['flexsat'] + %r\ntry:\n    runpy.run_module('flexsat', run_name='__main__')\n"
            "except SystemExit:\n    pass\nprint(' '.join(m for m in %r if m in sys.modules))" % (args, HEAVY))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.split("\n")[-2].split() if out.stdout.strip() else []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    child_cpu(COMMANDS['python -c "import numpy"'])           # warm the file cache
    times = {label: statistics.median(child_cpu(cmd) for _ in range(args.repeat)) for label, cmd in COMMANDS.items()}
    base = times['python -c "import numpy"']
    print(f"{'command':24s} {'CPU [ms]':>9s} {'ratio':>6s}  heavy imports")
    for label, cmd in COMMANDS.items():
        heavy = heavy_imports(cmd[2:]) if cmd[0] == "-m" else []
        print(f"{label:24s} {1e3 * times[label]:9.1f} {times[label] / base:6.2f}  {' '.join(heavy) or '-'}")


if __name__ == "__main__":
    main()
