"""Bad input gets a clear error naming the culprit and the documented exit code (docs/cosim.md, "Bad input"):
one test per row of that table."""
import json
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from flexsat.app import exit_codes
from flexsat.app.cli import COMMANDS, build_parser, main
from flexsat.app.validation_config import ConfigError, load_config
from flexsat.core import params as P
from flexsat.cosim.system import SystemDescriptionError, parse_system
from master_fmus import build_test_fmus

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("bad_input_fmus"))


def lag_system(fmus, stop=1.0, extra=""):
    return f"""
[system]
step = 0.01
stop_time = {stop}
[fmus.plant]
fmu = "{fmus['mt_lag']}"
feedthrough = "none"
parameters = {{ a = 2.0, b = 1.0, x0 = 1.0 }}
{extra}
"""


def write(folder: Path, text: str, name: str = "system.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(text)
    return folder / name


def problems(text: str) -> str:
    """Every problem of a system file, one a line."""
    with pytest.raises(SystemDescriptionError) as info:
        parse_system(text, Path("bad.toml"))
    assert str(info.value).startswith("bad.toml: ")
    return "\n".join(info.value.problems)


def source(body: str) -> str:
    return "[system]\nstep = 0.01\nstop_time = 1.0\n[fmus.a]\nfmu = 'x.fmu'\n[scenario]\nseed = 1\n" \
           "[[scenario.sources]]\nto = 'a.u'\n" + body


@pytest.mark.parametrize("body, expected", [
    ("kind = 'impulse'\namplitude = 10.0\nduration = -0.01\n",
     "scenario.sources[0].duration: expected a number > 0, found -0.01"),
    ("kind = 'random'\nstd = -0.1\n", "scenario.sources[0].std: expected a number >= 0, found -0.1"),
    ("kind = 'random'\nseed = 2.7\n", "scenario.sources[0].seed: expected an integer >= 0, found 2.7"),
    ("kind = 'sine'\nfrequency = 'fast'\n", "scenario.sources[0].frequency: expected a number >= 0, found 'fast'"),
    ("kind = 'impulse'\n", "scenario.sources[0].amplitude: expected a finite number, found nothing"),
])
def test_scenario_sources_are_checked_by_their_schema(body, expected):
    assert expected in problems(source(body))


def test_sources_and_command_limits_of_the_wrong_type_name_field_and_type():
    found = problems("[system]\nstep = 0.01\nstop_time = 1.0\n[fmus.a]\nfmu = 'x.fmu'\n[scenario]\nsources = 5\n"
                     "[metrics]\ncommand_limits = ['a', 1]\n")
    assert "scenario.sources: expected a list of tables, found 5" in found
    assert "metrics.command_limits[0]: expected a finite number, found 'a'" in found


def test_every_problem_of_a_file_is_reported_at_once():
    found = problems("[system]\nstep = -1\nstop_time = 'ten'\n[fmus.a]\nfmu = 3\n[rollback]\nenabled = 'yes'\n")
    assert {p.split(":")[0] for p in found.splitlines()} == {"system.step", "system.stop_time", "fmus.a.fmu",
                                                 "rollback.enabled"}


def test_a_random_scenario_of_1e5_s_is_parsed_in_bounded_memory():
    text = "[system]\nstep = 0.01\nstop_time = 1e5\n[fmus.a]\nfmu = 'x.fmu'\n" \
           "[[scenario.sources]]\nkind = 'random'\nto = 'a.u'\n"
    import scipy.signal  # noqa: F401 - imported before measuring: the module is not the table
    tracemalloc.start()
    t0 = time.perf_counter()
    desc = parse_system(text, Path("long.toml"))
    x = [desc.sources[0].value(t) for t in (0.0, 5e4, 99999.99)]
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6, f"{peak / 1e6:.0f} MB"          # a block of 2^16 samples, not 1e7
    assert seconds < 5.0 and np.all(np.isfinite(x)) and len(set(x)) == 3


def test_hub_radius_places_the_default_beams_and_is_one_source_of_truth(tmp_path):
    near = P.default_params()
    far = P.load(write(tmp_path, "[hub]\nradius = 1.0\n", "sat.toml"))
    assert [b.root for b in far.beams] == [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]
    from flexsat.plant.rom import CoupledROM
    f_far, f_near = CoupledROM(far).natural_frequencies()[:4], CoupledROM(near).natural_frequencies()[:4]
    assert np.max(f_far / f_near) > 1.05            # the rotation-coupled mode stiffens with the radius
    with pytest.raises(P.ParameterError, match=r"hub\.radius: expected a finite number in \[0, 1000\], found inf"):
        P.from_dict({"hub": {"radius": float("inf")}}, "sat.toml")
    full = P.default_params().to_dict()
    full["hub"]["radius"] = 1.0
    with pytest.raises(P.ParameterError, match=r"hub\.radius: expected no radius beside \[\[beams\]\]"):
        P.from_dict(full, "sat.toml")


def test_ragged_inertia_names_hub_inertia(tmp_path):
    path = write(tmp_path, "[hub]\ninertia = [[1.2, 0, 0], [0, 3.0], [0, 0, 8.0]]\n", "sat.toml")
    with pytest.raises(P.ParameterError) as info:
        P.load(path)
    assert str(info.value) == f"{path}: hub.inertia: expected a 3x3 matrix of numbers, found rows of lengths " \
                              "[3, 2, 3]"


def test_validation_configuration_is_checked_before_any_run(tmp_path, capsys):
    config = write(tmp_path, "truth_elements = 'ten'\n[tolerances]\nclosed_loop_rms_gap_percent = 'ten'\n",
                   "v.toml")
    with pytest.raises(ConfigError) as info:
        load_config(config)
    assert {p.split(":")[0] for p in info.value.problems} == {"truth_elements",
                                                              "tolerances.closed_loop_rms_gap_percent"}
    assert main(["validate", "--config", str(config), "--out", str(tmp_path / "out")]) == exit_codes.USAGE
    assert "truth_elements: expected an integer in [1, 200], found 'ten'" in capsys.readouterr().err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_out_that_is_a_file_or_unwritable_names_out(tmp_path, fmus, capsys):
    system = write(tmp_path, lag_system(fmus))
    a_file = write(tmp_path, "x", "file.txt")
    assert main(["run", str(system), "--out", str(a_file)]) == exit_codes.USAGE
    assert f"--out {a_file}: is an existing file, not a folder" in capsys.readouterr().err
    assert main(["run", str(system), "--out", str(a_file / "sub")]) == exit_codes.USAGE
    assert f"--out {a_file / 'sub'}: cannot write there" in capsys.readouterr().err
    assert main(["narx", "collect", "--out", str(tmp_path)]) == exit_codes.USAGE
    assert f"--out {tmp_path}: is a folder, not a file" in capsys.readouterr().err


def test_missing_reference_folder_is_found_before_the_run(tmp_path, fmus, capsys):
    system = write(tmp_path, lag_system(fmus))
    out = tmp_path / "out"
    assert main(["run", str(system), "--out", str(out), "--reference", str(tmp_path / "nope")]) == exit_codes.USAGE
    assert f"--reference {tmp_path / 'nope'}: no such folder" in capsys.readouterr().err
    assert not (out / "results.csv").exists()


def test_exit_codes_failed_run_and_help(tmp_path, fmus, capsys):
    failing = write(tmp_path, f"[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.bad]\nfmu = \"{fmus['mt_nan']}\"\n"
                              "parameters = { n_bad = 3 }\n", "nan.toml")
    assert main(["run", str(failing), "--out", str(tmp_path / "o")]) == exit_codes.INCOMPLETE
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["result"]["status"] == "failed"
    epilog = " ".join(exit_codes.EPILOG.split())
    assert epilog in " ".join(build_parser([]).format_help().split())
    for name in COMMANDS:
        sub = build_parser([name])._subparsers._group_actions[0].choices[name]
        assert epilog in " ".join(sub.format_help().split()), name
    narx = build_parser(["narx"])._subparsers._group_actions[0].choices["narx"]
    assert epilog in " ".join(narx._subparsers._group_actions[0].choices["train"].format_help().split())


def interrupt_run(system, out):
    """`flexsat run system --out out` in a subprocess, SIGINT once results.csv has 50 rows: asserts the exit
    code and message; returns (the CSV rows, summary.json)."""
    code = "import sys; from flexsat.app.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, "run", str(system), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if (out / "results.csv").exists() and len((out / "results.csv").read_text().splitlines()) > 50:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == exit_codes.INTERRUPTED, stderr
    assert "interrupted at t = " in stderr and "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["result"]["status"] == "interrupted"
    return (out / "results.csv").read_text().splitlines()[1:], summary


def test_sigint_during_a_run_stops_between_steps_and_keeps_the_rows(tmp_path, fmus):
    system = write(tmp_path, lag_system(fmus, stop=2000.0))
    rows, summary = interrupt_run(system, tmp_path / "out")
    assert len(rows) == summary["result"]["steps"] + 1 > 50
    assert float(rows[-1].split(",")[0]) == pytest.approx(summary["result"]["time"])


def test_sigint_on_the_compiled_loop_stops_after_a_chunk_and_keeps_the_rows(tmp_path, c_fmu):
    """The C amplifier alone runs on the compiled stepping loop (cosim/stepping.py): a SIGINT stops the run at
    the end of a chunk, every row so far on disk."""
    system = write(tmp_path, f'[system]\nstep = 0.001\nstop_time = 2000.0\n[fmus.amp]\nfmu = "{c_fmu()}"\n'
                             '[[scenario.sources]]\nkind = "sine"\nto = "amp.u"\namplitude = 1.0\n')
    rows, summary = interrupt_run(system, tmp_path / "out")
    assert len(rows) == summary["result"]["steps"] + 1 > 50 and summary["result"]["steps"] % 256 == 0
    assert float(rows[-1].split(",")[0]) == pytest.approx(summary["result"]["time"])


@pytest.fixture(scope="module")
def fmu_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("bad_input_fmu_cache")


def test_a_parameter_that_breaks_our_fmu_is_named_before_the_first_step(tmp_path, fmu_cache, capsys):
    text = (ROOT / "scenarios" / "pd_rom_impulse.toml").read_text()
    text = text.replace("parameters = { seed = 1 }", 'parameters = { seed = 1, "params.beams[2].thickness" = -0.002 }')
    text = text.replace('open_loop = "open_loop_impulse.toml"', "")
    system = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", str(system), "--out", str(out), "--fmu-cache", str(fmu_cache)]) == exit_codes.USAGE
    err = capsys.readouterr().err
    assert "fmus.plant.parameters: FMU 'plant'" in err and "beams[1].thickness: expected a number > 0, found " \
                                                            "-0.002" in err
    assert "params.beams[2].thickness = -0.002" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["result"]["status"] == "invalid"
    assert any("beams[1].thickness" in p for p in summary["result"]["problems"])
    assert not (out / "results.csv").exists()


def test_a_run_that_fails_at_initialisation_still_says_why_in_summary_json(tmp_path, capsys):
    """No row was recorded: no metrics, but summary.json with the failure, and exit code 3."""
    from tests.fmi3probe.build import build_probe
    probe = build_probe(tmp_path / "probe")
    system = write(tmp_path, f'[system]\nstep = 0.01\nstop_time = 0.1\n[fmus.p]\nfmu = "{probe}"\n'
                             "parameters = { get_error = 1 }\n")
    assert main(["run", str(system), "--out", str(tmp_path / "out")]) == exit_codes.INCOMPLETE
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["result"]["status"] == "failed" and summary["result"]["steps"] == 0
    assert "fmi3GetInt64 failed" in summary["result"]["failure"]["reason"] and summary["metrics"] == {}
    assert "fmi3GetInt64 failed" in capsys.readouterr().err


def test_a_broken_open_loop_twin_is_named_before_anything_runs(tmp_path, fmus, capsys):
    twin = write(tmp_path, lag_system(fmus).replace("stop_time = 1.0", "stop_time = 'ten'"), "twin.toml")
    system = write(tmp_path, lag_system(fmus, extra='[metrics]\nopen_loop = "twin.toml"\n'))
    assert main(["run", str(system), "--out", str(tmp_path / "out")]) == exit_codes.USAGE
    assert f"{twin}: system.stop_time: expected a finite number, found 'ten'" in capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["result"]["status"] == "invalid" and str(twin) in summary["result"]["message"]
    assert not (tmp_path / "out" / "results.csv").exists()
