import json
import re
import subprocess
import sys

import pytest

import pytest

from flexsat.app.cli import main

HEAVY = ("torch", "exudyn", "matplotlib", "fmpy", "pythonfmu", "scipy")


def test_modes_json_clamped_gives_euler_bernoulli(capsys):
    assert main(["modes", "--clamped", "--bare", "--json"]) == 0       # bare beams: Euler-Bernoulli's closed form
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "rom" and out["clamped"] is True and out["bare"] is True
    assert abs(out["frequencies_hz"][0] - 1.6333) < 1e-4
    assert main(["modes", "--clamped", "--json"]) == 0                 # patches in: 0.74 % lower
    assert json.loads(capsys.readouterr().out)["frequencies_hz"][0] == pytest.approx(1.6333 * (1 - 0.00735), rel=1e-4)


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for command in ("modes", "demo", "build-fmus", "run", "validate", "narx"):
        assert command in out


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["validate", "--help"], ["build-fmus", "--help"]])
def test_help_imports_no_heavy_library_and_pins_blas(argv):
    """Lazy imports (app/cli.py): help needs neither torch, Exudyn, matplotlib, fmpy nor scipy; BLAS is pinned
    to one thread before numpy loads (core/blas.py). Timed in bench/cli_startup.py."""
    code = ("import os, sys\nfrom flexsat.app.cli import main\ntry:\n    main(%r)\nexcept SystemExit:\n    pass\n"
            "print([m for m in %r if m in sys.modules], os.environ['OPENBLAS_NUM_THREADS'])" % (argv, HEAVY))
    env = {k: v for k, v in __import__("os").environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.strip().splitlines()[-1] == "[] 1"


def test_demo_runs_the_default_validation_with_no_argument(tmp_path, monkeypatch, capsys):
    """The README's main job: `flexsat demo` from an empty folder."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    passed = re.search(r"^(\d+) of (\d+) checks passed$", out, re.MULTILINE)
    assert passed and passed[1] == passed[2] and int(passed[2]) >= 12, out     # every check, not "0 of 12"
    assert "report:" in out
    metrics = json.loads((tmp_path / "flexsat-demo" / "metrics.json").read_text())
    assert set(metrics["closed_loop"]) == {"pd_pareto", "nmpc", "narx"}
    report = (tmp_path / "flexsat-demo" / "report.html").read_text()
    # the paper's figure pairs against the PD tuned on its effort, not the swept-best PD that bangs (issue 16)
    assert "Fig. 7 / 8" in report and "PD: the Pareto PD (`pd_pareto`)" in report
    assert (tmp_path / "flexsat-demo" / "report.html").stat().st_size > 100_000


def test_blas_and_torch_threads_are_pinned_when_already_loaded():
    """An FMU's host has loaded numpy (and torch for the NARX FMU) before the slave starts: pin_blas_threads
    limits them at run time (core/blas.py)."""
    code = ("import numpy, torch\ntorch.set_num_threads(2)\nfrom flexsat.core.blas import pin_blas_threads\n"
            "print(pin_blas_threads(), torch.get_num_threads())")
    env = {k: v for k, v in __import__("os").environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    counts, torch_threads = out.stdout.rsplit(" ", 1)
    assert counts.strip("[]").split(", ") == ["1"] * len(counts.strip("[]").split(", ")) and counts != "[]"
    assert torch_threads.strip() == "1"
