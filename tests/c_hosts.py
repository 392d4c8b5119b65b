"""The C programs of tests/chost/ driven from the tests of the C FMUs: the plain host (FMI 2 or, compiled with
-DHOST_FMI3, FMI 3), its win64 build under Wine, and the random call-sequence programs under ASan + UBSan.

    host_arguments(md, starts, printed=None) -> the host's arguments after GUID, STEPS, DT
    compile_host(windows=False, fmi_version=2) -> Path of the host program (host*.exe: a win64 program)
    host_rows(fmu, folder, starts, steps, ...) -> the rows the host prints for the linux64 binary, and, with
                                                 wine=True, for the win64 binary run under Wine
    fuzz_under_sanitizers(fmu, folder, seeds, ...) -> the counts the program prints, summed over the seeds

Wine and mingw are installed by .ci/run with apt-get (wine64, gcc-mingw-w64-x86-64); a test that needs them skips
with NO_WINE / NO_MINGW, which say that the install failed.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy
import numpy as np
from fmpy import read_model_description

from flexsat.fmus.c import build as cbuild
from flexsat.fmus.c.build import FMI_HEADERS

CHOST = Path(__file__).parent / "chost"
HOST = CHOST / "host.c"
MINGW = shutil.which("x86_64-w64-mingw32-gcc")
WINE = shutil.which("wine64") or shutil.which("wine") or next(
    (p for p in ("/usr/lib/wine/wine64",) if os.access(p, os.X_OK)), None)
NO_MINGW = ("x86_64-w64-mingw32-gcc is not installed (.ci/run installs gcc-mingw-w64-x86-64 with apt-get; "
            "that install failed here)")
NO_WINE = "wine64 is not installed (.ci/run installs wine64 with apt-get; that install failed here)"
# Where each FMI version keeps the binaries of each platform (FMI 2.0 section 2.4, FMI 3.0 section 2.5.1).
PLATFORMS = {2: {"linux": ("linux64", ".so"), "windows": ("win64", ".dll")},
             3: {"linux": ("x86_64-linux", ".so"), "windows": ("x86_64-windows", ".dll")}}
_LETTERS = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Boolean": "b"}


def host_arguments(md, starts: dict, printed: tuple[int, int] | None = None) -> list[str]:
    """FIRST_OUTPUT_VR N_OUTPUTS and the start values / held inputs `starts` {name: value} of the host; printed:
    (first value reference, count) of the Reals to print, by default the outputs (contiguous in our FMUs)."""
    if printed is None:
        refs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        assert refs == list(range(refs[0], refs[0] + len(refs)))
        printed = (refs[0], len(refs))
    by_name = {v.name: v for v in md.modelVariables}
    args = [str(printed[0]), str(printed[1])]
    for name, value in starts.items():
        v = by_name[name]
        real = _LETTERS[v.type] == "r"
        prefix = "u" if v.causality == "input" else _LETTERS[v.type]
        args.append(f"{prefix}{v.valueReference}={repr(float(value)) if real else int(value)}")
    return args


def compile_host(windows: bool = False, fmi_version: int = 2) -> Path:
    """tests/chost/host.c built with gcc (or mingw: host.exe) as an FMI `fmi_version` host; kept in the build
    cache (fmus/c/build.py cache_dir()/../c_hosts) under a hash of its source and command."""
    version = ["-DHOST_FMI3"] if fmi_version == 3 else []
    compiler, libraries = (MINGW, []) if windows else ("gcc", ["-ldl"])
    flags = ["-std=c99", *cbuild.WARNINGS, *version, f"-I{FMI_HEADERS}"]
    key = hashlib.sha256(HOST.read_bytes() + " ".join([compiler, *flags, *libraries, fmpy.__version__]).encode())
    exe = cbuild.cache_dir().parent / "c_hosts" / f"host{fmi_version}_{key.hexdigest()[:16]}{'.exe' if windows else ''}"
    if not exe.is_file():
        exe.parent.mkdir(parents=True, exist_ok=True)
        partial = exe.with_name(f"{os.getpid()}.{exe.name}")
        subprocess.run([compiler, *flags, "-o", str(partial), str(HOST), *libraries], check=True)
        partial.replace(exe)
    return exe


def wine_environment() -> dict:
    """Wine's settings for the tests: quiet, one prefix kept in the user's cache (made on first use, ~1 min)."""
    return dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(Path.home() / ".cache" / "flexsat" / "wine"))


def host_rows(fmu: Path, folder: Path, starts: dict, steps: int, dt: float = 0.01, fmi_version: int = 2,
              printed: tuple[int, int] | None = None, host: Path | None = None,
              wine: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Unzip `fmu` into `folder` and run its linux64 binary with the host (`host`, else compile_host's) for
    `steps` steps of `dt` [s]: the printed rows (after initialisation and after each step). With `wine`, also its
    win64 binary with the win64 host under Wine: (linux rows, Wine rows)."""
    md = read_model_description(str(fmu))
    identifier = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    args = [md.guid, str(steps), repr(dt), *host_arguments(md, starts, printed)]

    def run(platform: str, command: list[str], env: dict | None) -> np.ndarray:
        directory, suffix = PLATFORMS[fmi_version][platform]
        # Output to files, not pipes: the wineserver that wine starts inherits the pipes and stays ~3 s after
        # the program has ended; reading a pipe to its end would wait for it.
        with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
            done = subprocess.run([*command, str(folder / "binaries" / directory / f"{identifier}{suffix}"), *args],
                                  stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env, timeout=600)
            out.seek(0)
            err.seek(0)
            assert done.returncode == 0, f"{platform} host: {err.read()[-3000:]}"
            rows = np.loadtxt(out.read().splitlines(), ndmin=2)
        assert rows.shape == (steps + 1, int(args[4]))
        return rows

    linux = run("linux", [str(host or compile_host(fmi_version=fmi_version))], {"PATH": "/usr/bin:/bin"})
    if not wine:
        return linux
    exe = compile_host(windows=True, fmi_version=fmi_version)
    return linux, run("windows", [WINE, str(exe)], wine_environment())


def fuzz_under_sanitizers(fmu: Path, folder: Path, seeds: int, calls: int = 4000, resources: bool = False,
                          program: str = "fuzz.c") -> list[int]:
    """Unzip `fmu` into `folder`, build tests/chost/`program` (fuzz.c: FMI 2, fuzz3.c: FMI 3) with the FMU's
    sources under AddressSanitizer (leaks too) and UBSan, run `seeds` sequences of `calls` calls (given the
    resources/ URI if `resources`); each must exit 0. Returns the numbers the program prints ("steps N ...")
    summed over the seeds: [successful doSteps, ...]."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    exe = folder / Path(program).stem
    sources = sorted(str(p) for p in (folder / "sources").glob("*.c"))
    subprocess.run(["gcc", "-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    "-fno-omit-frame-pointer", *cbuild.WARNINGS, f"-I{FMI_HEADERS}", f"-I{folder / 'sources'}",
                    "-o", str(exe), str(CHOST / program), *sources, "-lm"], check=True)
    totals: list[int] = []
    for seed in range(seeds):
        uri = [(folder / "resources").as_uri()] if resources else []
        done = subprocess.run([str(exe), str(seed), str(calls), *uri], capture_output=True, text=True, timeout=600,
                              env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=1"))
        assert done.returncode == 0, done.stderr[-3000:]
        counts = [int(w) for w in done.stdout.split()[1::2]]
        totals = [a + b for a, b in zip(totals, counts)] if totals else counts
    return totals
