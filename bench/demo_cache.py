"""A second `flexsat demo` against the first: the NARX design and the FMUs come from the FMU cache.

    python bench/demo_cache.py [--reduced]

Runs, each in a fresh interpreter with an empty FMU cache folder of its own (cosim/resolve.py):
    first    `flexsat demo --out A --fmu-cache C`            builds every FMU and trains the NARX design
    second   `flexsat demo --out B --fmu-cache C`            the same sources, parameters and seed: reuses them
    fresh    `flexsat demo --out D --fmu-cache C --fresh`    rebuilds them although they are cached
and prints the CPU time (user + system of the child, `resource.getrusage(RUSAGE_CHILDREN)`, so other load on a
shared machine does not enter) of each, and the ratios second / first (aim: at most 0.4, docs/cosim.md) and
fresh / first (about 1). It checks that only the second run says it reused the cache. `--reduced` runs
`flexsat validate --reduced` instead of the demo (the same FMUs and design, shorter runs).
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

REUSED = "reused from the FMU cache"


def run(args: list[str]) -> tuple[float, str]:
    """(CPU seconds, stdout) of `python -m flexsat ARGS` in a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-m", "flexsat", *args], capture_output=True, text=True, env=os.environ)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode not in (0, 1):          # 1: a check failed, still a complete run
        raise SystemExit(f"flexsat {' '.join(args)} failed ({out.returncode}):\n{out.stderr}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), out.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reduced", action="store_true", help="flexsat validate --reduced instead of the demo")
    options = parser.parse_args()
    command = ["validate", "--reduced"] if options.reduced else ["demo"]
    with tempfile.TemporaryDirectory(prefix="flexsat_demo_cache_") as tmp:
        base = Path(tmp)
        cache = ["--fmu-cache", str(base / "cache")]
        times, outputs = {}, {}
        for label, extra in (("first", []), ("second", []), ("fresh", ["--fresh"])):
            times[label], outputs[label] = run(command + ["--out", str(base / label)] + cache + extra)
            print(f"{label:7s} {times[label]:8.1f} s CPU   {'reused the cache' if REUSED in outputs[label] else 'built'}",
                  flush=True)
    if REUSED in outputs["first"] or REUSED not in outputs["second"] or REUSED in outputs["fresh"]:
        raise SystemExit("only the second run should say that it reused the cache")
    print(f"second / first = {times['second'] / times['first']:.2f}   (aim <= 0.40)")
    print(f"fresh / first  = {times['fresh'] / times['first']:.2f}")


if __name__ == "__main__":
    main()
