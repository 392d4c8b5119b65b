"""Python FMUs declare what they import (resources/requirements.txt) and run in an environment holding only that."""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from flexsat.fmus.build import build_fmu

CACHE = Path(os.environ.get("FLEXSAT_CACHE", Path.home() / ".cache" / "flexsat"))


def _venv_with(requirements: list[str]) -> Path:
    """A virtual environment (no system site packages, no flexsat) with `requirements` and fmpy as the host;
    kept between sessions, keyed by the requirement list."""
    key = hashlib.sha256("\n".join(requirements).encode()).hexdigest()[:12]
    folder = CACHE / f"venv-fmu-{key}"
    python = folder / "bin" / "python"
    if not (folder / "ready").exists():
        shutil.rmtree(folder, ignore_errors=True)
        subprocess.run(["python3", "-m", "venv", str(folder)], check=True)
        done = subprocess.run([str(python), "-m", "pip", "install", "-q", *requirements, "fmpy"],
                              capture_output=True, text=True)
        assert done.returncode == 0, f"pip install {requirements} failed:\n{done.stderr[-2000:]}"
        (folder / "ready").write_text("\n".join(requirements))
    return python


@pytest.mark.parametrize("name", ["pd_controller", "rom_plant"])
def test_a_python_fmu_runs_with_only_its_declared_requirements(tmp_path, name):
    path = build_fmu(name, tmp_path)
    with zipfile.ZipFile(path) as z:
        requirements = z.read("resources/requirements.txt").decode().split()
    assert any(r.startswith("numpy==") for r in requirements) and any(r.startswith("pythonfmu==") for r in requirements)
    assert not any(r.startswith(("tomli", "flexsat")) for r in requirements)
    python = _venv_with(requirements)
    script = (f"from fmpy import simulate_fmu\nr = simulate_fmu({str(path)!r}, stop_time=0.1, step_size=0.01)\n"
              f"print(len(r))\n")
    done = subprocess.run([str(python), "-c", script], capture_output=True, text=True, cwd=tmp_path,
                          env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert int(done.stdout.split()[-1]) == 11
