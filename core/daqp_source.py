"""DAQP's C sources (MIT, Arnstrom et al.), taken at build time from DAQP's PyPI sdist: compiled into the C NMPC
FMU (fmus/c/nmpc_controller_spec.py) and into the Python NMPC's compiled step (controllers/nmpc_native.py).

    daqp_sources() -> dict[file name, text]      csrc/src/*.c, csrc/include/*.h and the licence, flat

The repository holds none of DAQP's code: the source distribution of the daqp version installed for the Python
NMPC (the same solver, so the C and Python controllers run one QP method) is fetched with
`pip download --no-binary daqp --no-deps daqp==VERSION` into $FLEXSAT_CACHE/daqp (default ~/.cache/flexsat/daqp)
once and read from there afterwards; an sdist already in that folder is used without the network.
"""
from __future__ import annotations

import functools
import os
import subprocess
import sys
import tarfile
from importlib import metadata
from pathlib import Path, PurePosixPath




class DaqpSourceUnavailable(RuntimeError):
    """DAQP's sdist is neither in the cache nor downloadable (the message says where to put it)."""


FALLBACK_VERSION = "0.11.0"       # the version measured here (docs/fmus.md), if daqp is not installed


def daqp_version() -> str:
    try:
        return metadata.version("daqp")
    except metadata.PackageNotFoundError:
        return FALLBACK_VERSION


def cache_dir() -> Path:
    root = os.environ.get("FLEXSAT_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "flexsat") / "daqp"


def sdist_path(version: str | None = None) -> Path:
    """The cached sdist of DAQP `version`, downloaded with pip on first use; DaqpSourceUnavailable if
    unobtainable."""
    version = version or daqp_version()
    folder = cache_dir()
    target = folder / f"daqp-{version}.tar.gz"
    if target.is_file():
        return target
    where = f"Put daqp-{version}.tar.gz from https://pypi.org/project/daqp/#files into {folder}"
    if not Path(sys.executable).name.lower().startswith("python"):
        # an embedded interpreter (a Python FMU in another tool): sys.executable is the tool, not a Python with pip
        raise DaqpSourceUnavailable(f"DAQP {version}'s source distribution is not in {folder}, and this process "
                                    f"({sys.executable}) cannot run pip to download it. {where}")
    folder.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "pip", "download", "--no-binary", "daqp", "--no-deps",
               "-q", "-d", str(folder), f"daqp=={version}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 or not target.is_file():
        raise DaqpSourceUnavailable(f"DAQP {version}'s source distribution is not in {folder} and pip "
                                    f"could not download it ({' '.join(command)}):\n{done.stderr[-2000:]}\n{where}")
    return target


@functools.lru_cache(maxsize=None)
def daqp_sources(version: str | None = None) -> dict[str, str]:
    """File name -> text of DAQP's C library (sources, headers) and its licence as daqp_LICENSE.txt."""
    version = version or daqp_version()
    out = {}
    with tarfile.open(sdist_path(version)) as tar:
        for member in tar.getmembers():
            path = PurePosixPath(member.name)
            parts = path.parts
            if not member.isfile() or len(parts) < 2:
                continue
            keep = (len(parts) == 4 and parts[1] == "csrc" and parts[2] in ("src", "include")
                    and path.suffix in (".c", ".h"))
            if keep or parts[1:] == ("LICENSE",):
                name = "daqp_LICENSE.txt" if parts[1:] == ("LICENSE",) else path.name
                out[name] = tar.extractfile(member).read().decode()
    if not any(n.endswith(".c") for n in out) or "api.h" not in out:
        raise DaqpSourceUnavailable(f"{sdist_path(version)} holds no csrc/ (not a DAQP sdist?)")
    return out
