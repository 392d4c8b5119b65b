"""The co-simulation master: system-file checks, stepping orders against closed-form recurrences, rollback,
failure handling, awkward FMUs, the ROM + PD FMUs against the in-process closed loop, `flexsat run` end to end."""
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.pd import PDController
from flexsat.core import metrics
from flexsat.app.cli import main
from flexsat.cosim.master import Master
from flexsat.cosim.recorder import Recorder
from flexsat.cosim.runner import load_results
from flexsat.cosim.system import SystemDescriptionError, check_system, parse_system
from master_fmus import build_test_fmus, description_fmu
from flexsat.plant.disturbances import DisturbanceSet, Impulse
from flexsat.plant.rom_plant import ROMPlant


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory.mktemp("master_fmus"))


def write(tmp_path, text, name="system.toml"):
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / name
    path.write_text(text)
    return path


def run_master(tmp_path, text, fmu_dir=None, compiled=None):
    """Parse, check and run a system given as TOML text; returns (master, result, recorder)."""
    desc = parse_system(text, write(tmp_path, text))
    checked = check_system(desc, fmu_dir)
    recorder = Recorder.for_ports(tmp_path / "out", checked.record, desc.n_steps + 1, {"system_toml": text})
    master = Master(checked, recorder, compiled=compiled)
    result = master.run()
    recorder.close(result.to_dict())
    return master, result, recorder


def run_text(tmp_path, text, fmu_dir=None):
    """Parse, check and run a system given as TOML text; returns (result, recorder)."""
    return run_master(tmp_path, text, fmu_dir)[1:]


def loop_system(fmus, order, stop=1.0, step=0.1, extra=""):
    return f"""
[system]
step = {step}
stop_time = {stop}
order = "{order}"
sequence = ["ctrl", "plant"]
[fmus.plant]
fmu = "{fmus['mt_lag']}"
feedthrough = "none"
parameters = {{ a = 2.0, b = 1.0, x0 = 1.0 }}
[fmus.ctrl]
fmu = "{fmus['mt_gain']}"
feedthrough = "none"
parameters = {{ k = 3.0 }}
[[connections]]
from = "plant.y"
to = "ctrl.y"
[[connections]]
from = "ctrl.u"
to = "plant.u"
{extra}
"""


# --- stepping orders ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_stepping_orders_follow_their_recurrences(tmp_path, fmus, order):
    """x' = -2 x + u, u = -3 y sampled. Gauss-Seidel (ctrl first): x+ = (phi - 3 gamma) x. Jacobi: the plant
    holds the controller output of the previous exchange, c+ = -3 x, x+ = phi x + gamma c."""
    result, rec = run_text(tmp_path, loop_system(fmus, order))
    assert result.status == "completed" and result.steps == 10
    h, a = 0.1, 2.0
    phi, gamma = math.exp(-a * h), (1 - math.exp(-a * h)) / a
    x, c, expected = 1.0, 0.0, [1.0]
    for _ in range(10):
        if order == "gauss-seidel":
            x = (phi - 3 * gamma) * x
        else:
            x, c = phi * x + gamma * c, -3 * x
        expected.append(x)
    assert np.allclose(rec.signal("plant.y"), expected, rtol=0, atol=1e-14)
    assert np.allclose(rec.time, np.arange(11) * h, atol=1e-12)


def test_jacobi_and_gauss_seidel_differ_by_the_one_step_delay(tmp_path, fmus):
    _, gs = run_text(tmp_path / "gs", loop_system(fmus, "gauss-seidel"))
    _, jac = run_text(tmp_path / "jac", loop_system(fmus, "jacobi"))
    assert gs.signal("plant.y")[1] != jac.signal("plant.y")[1]


# --- rollback -------------------------------------------------------------------------------------------------
def stiff_system(fmus, rollback: bool, refinements=3):
    return f"""
[system]
step = 0.1
stop_time = 0.5
[fmus.stiff]
fmu = "{fmus['mt_stiff']}"
parameters = {{ a = 5.0, b = 2.0, x0 = 1.0, h_max = 0.03 }}
[[scenario.sources]]
kind = "sine"
to = "stiff.u"
amplitude = 1.0
frequency = 0.0
start = -1.0
[rollback]
enabled = {str(rollback).lower()}
max_refinements = {refinements}
"""


def test_rollback_redoes_discarded_steps_in_substeps_and_restores_the_state(tmp_path, fmus):
    """Every 0.1 s step exceeds h_max = 0.03: it is discarded, rolled back and redone as 4 x 0.025 s (two
    halvings). With u constant (sin of frequency 0 from t = -1 is 0: u = 0) the result is the exact
    x0 e^{-a t}; a state not restored would have advanced twice."""
    result, rec = run_text(tmp_path, stiff_system(fmus, rollback=True))
    assert result.status == "completed", result.message
    assert result.rejections == 5 * (1 + 2)        # per step: the full step, then both halves
    assert np.allclose(rec.signal("stiff.y"), np.exp(-5.0 * rec.time), rtol=1e-12)


def test_without_rollback_a_discard_stops_the_run_naming_the_fmu(tmp_path, fmus):
    result, rec = run_text(tmp_path, stiff_system(fmus, rollback=False))
    assert result.status == "failed"
    assert result.failure.fmu == "stiff" and result.failure.step == 1
    assert "discarded" in result.message and rec.rows == 1


def test_rollback_gives_up_after_max_refinements(tmp_path, fmus):
    result, _ = run_text(tmp_path, stiff_system(fmus, rollback=True, refinements=1))
    assert result.status == "failed" and "halvings" in result.failure.reason


def test_max_change_rejects_a_step_and_the_substeps_match_the_fine_recurrence(tmp_path, fmus):
    """A bound |dy| <= 0.3 rejects the first 0.1 s step of the closed loop (dy = 0.45); it is redone as two
    half steps (dy = 0.24, 0.18) with an exchange in between: the Gauss-Seidel recurrence at h = 0.05."""
    extra = '[rollback]\nenabled = true\nmax_refinements = 1\nmax_change = { "plant.y" = 0.3 }'
    result, rec = run_text(tmp_path, loop_system(fmus, "gauss-seidel", stop=0.1, extra=extra))
    assert result.status == "completed" and result.rejections == 1
    h = 0.05
    phi, gamma = math.exp(-2 * h), (1 - math.exp(-2 * h)) / 2
    assert rec.signal("plant.y")[-1] == pytest.approx((phi - 3 * gamma) ** 2, abs=1e-14)


# --- failures ---------------------------------------------------------------------------------------------------
def test_nan_at_step_k_keeps_rows_before_and_says_where(tmp_path, fmus):
    text = f"""
[system]
step = 0.01
stop_time = 1.0
[fmus.bad]
fmu = "{fmus['mt_nan']}"
parameters = {{ n_bad = 7 }}
"""
    result, rec = run_text(tmp_path, text)
    assert result.status == "failed" and result.steps == 6
    f = result.failure
    assert (f.fmu, f.variable, f.step) == ("bad", "y", 7) and f.time == pytest.approx(0.06)
    assert "nan" in f.reason
    time, signals = load_results(tmp_path / "out")
    assert len(time) == 7 and np.array_equal(signals["bad.y"], np.arange(7.0))
    mat = loadmat(tmp_path / "out" / "results.mat")
    assert mat["values"].shape == (7, 1)
    status = json.loads(str(mat["metadata_json"][0]))["status"]
    assert status["status"] == "failed" and status["failure"]["variable"] == "y"


def test_awkward_fmu_runs_without_crashing(tmp_path, fmus):
    """Fixed step, strict time continuity, no state get/set, no output before the first step."""
    text = f"""
[system]
step = 0.01
stop_time = 0.3
[fmus.odd]
fmu = "{fmus['mt_awkward']}"
parameters = {{ h = 0.01 }}
"""
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed", result.message
    assert any("before its first step" in n for n in result.notes)
    y = rec.signal("odd.y")
    assert y[0] == 0.0 and np.allclose(y[1:], rec.time[1:], atol=1e-12)


def test_a_step_the_fmu_refuses_is_a_named_failure(tmp_path, fmus):
    text = f"""
[system]
step = 0.02
stop_time = 0.1
[fmus.odd]
fmu = "{fmus['mt_awkward']}"
parameters = {{ h = 0.01 }}
"""
    result, _ = run_text(tmp_path, text)
    assert result.status == "failed" and result.failure.fmu == "odd" and result.failure.step == 1


# --- system checks ------------------------------------------------------------------------------------------
@pytest.fixture
def md_fmus(tmp_path):
    """Description-only FMUs: a plant (y has no feedthrough), a controller with feedthrough u <- y, a counter
    with an Integer output, and one without state get/set."""
    return {
        "plant": description_fmu(tmp_path / "plant.fmu", [("u", "input", "Real", "0"), ("d", "input", "Real", None),
                                                          ("y", "output", "Real", None),
                                                          ("gain", "parameter", "Real", "1")], {"y": []}),
        "ctrl": description_fmu(tmp_path / "ctrl.fmu", [("y", "input", "Real", "0"), ("u", "output", "Real", None)]),
        "count": description_fmu(tmp_path / "count.fmu", [("n", "output", "Integer", None)], {"n": []},
                                 can_get_set_state=False),
    }


def problems_of(tmp_path, text):
    with pytest.raises(SystemDescriptionError) as info:
        check_system(parse_system(text, write(tmp_path, text)))
    return info.value.problems


def base(md, connections, extra=""):
    return f"""
[system]
step = 0.01
stop_time = 1.0
[fmus.plant]
fmu = "{md['plant']}"
parameters = {{ d = 0.0 }}
[fmus.ctrl]
fmu = "{md['ctrl']}"
[fmus.count]
fmu = "{md['count']}"
{connections}
{extra}
"""


def conn(a, b):
    return f'[[connections]]\nfrom = "{a}"\nto = "{b}"\n'


def test_a_valid_system_passes_the_checks(tmp_path, md_fmus):
    text = base(md_fmus, conn("plant.y", "ctrl.y") + conn("ctrl.u", "plant.u"))
    checked = check_system(parse_system(text, write(tmp_path, text)))
    assert [(a.name, b.name) for a, b in checked.connections] == [("plant.y", "ctrl.y"), ("ctrl.u", "plant.u")]


@pytest.mark.parametrize("connections, extra, expected", [
    (conn("plnt.y", "ctrl.y"), "", "unknown FMU 'plnt'"),
    (conn("plant.yy", "ctrl.y"), "", "no variable 'yy'; did you mean y"),
    (conn("plant.y", "ctrl.u"), "", "causality mismatch: ctrl.u is 'output'"),
    (conn("plant.u", "ctrl.y"), "", "causality mismatch: plant.u is 'input'"),
    (conn("count.n", "plant.u"), "", "type mismatch: count.n is Integer, plant.u is Real"),
    (conn("plant.y", "ctrl.y") + conn("plant.y", "ctrl.y"), "", "input ctrl.y is already driven by plant.y"),
    ("", "", "input plant.d is not connected and has no start value"),
    (conn("plant.y", "ctrl.y"), "[rollback]\nenabled = true", "FMU 'count' cannot get and set its state"),
    (conn("plant.y", "ctrl.y"), '[[scenario.sources]]\nkind = "impulse"\nto = "plant.z"\namplitude = 5.0',
     "no variable 'z'"),
    (conn("plant.y", "ctrl.y"), '[[scenario.sources]]\nkind = "impulse"\nto = "ctrl.y"\namplitude = 5.0',
     "input ctrl.y is already driven"),
    (conn("plant.y", "ctrl.y"), '[record]\nvariables = ["plant.nothing*"]', "matches no input or output"),
])
def test_each_check_names_its_culprit(tmp_path, md_fmus, connections, extra, expected):
    text = base(md_fmus, connections, extra)
    if "not connected" in expected:
        text = text.replace("parameters = { d = 0.0 }", "")
    problems = problems_of(tmp_path, text)
    assert any(expected in p for p in problems), problems


def test_algebraic_loop_is_found_from_the_dependencies(tmp_path):
    """Two FMUs whose outputs have no `dependencies` attribute feed through (FMI semantics): a loop."""
    a = description_fmu(tmp_path / "a.fmu", [("u", "input", "Real", "0"), ("y", "output", "Real", None)])
    b = description_fmu(tmp_path / "b.fmu", [("u", "input", "Real", "0"), ("y", "output", "Real", None)])
    text = f"""
[system]
step = 0.1
stop_time = 1.0
[fmus.a]
fmu = "{a}"
[fmus.b]
fmu = "{b}"
{conn("a.y", "b.u")}{conn("b.y", "a.u")}"""
    problems = problems_of(tmp_path, text)
    assert any("algebraic loop" in p and all(
        edge in p for edge in ("a.y -> b.u", "b.u -> b.y", "b.y -> a.u", "a.u -> a.y")) for p in problems), problems
    check_system(parse_system(text.replace('fmu = "' + str(b) + '"', f'fmu = "{b}"\nfeedthrough = "none"'),
                              write(tmp_path, text)))


@pytest.mark.parametrize("text, expected", [
    ("[system]\nstep = 0.03\nstop_time = 1.0\n[fmus.a]\nfmu = 'x.fmu'", "system.stop_time: expected a whole number of steps of 0.03 s"),
    ("[system]\nstep = 0.1\nstop_time = 1.0\nordr = 'jacobi'\n[fmus.a]\nfmu = 'x.fmu'", "system.ordr: expected one of the keys"),
    ("[system]\nstep = 0.1\nstop_time = 1.0\norder = 'newton'\n[fmus.a]\nfmu = 'x.fmu'", "system.order: expected one of 'gauss-seidel', 'jacobi', found 'newton'"),
    ("[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.a]\nfmu = 'missing.fmu'", "no FMU file"),
    ("[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.a]\nfmu = 'not_ours'", "neither a .fmu file nor one of our"),
    ("[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.a]\nfmu = 'x.fmu'\n[[scenario.sources]]\nkind = 'step'\n"
     "to = 'a.u'", "scenario.sources[0].kind: expected one of 'impulse', 'random', 'sine', found 'step'"),
])
def test_file_level_errors(tmp_path, text, expected):
    problems = problems_of(tmp_path, text)
    assert any(expected in p for p in problems), problems


def test_parameter_override_is_checked(tmp_path, md_fmus):
    text = base(md_fmus, conn("plant.y", "ctrl.y")).replace("{ d = 0.0 }", '{ d = 0.0, gain = "big", y = 1.0 }')
    problems = problems_of(tmp_path, text)
    assert any("type mismatch: gain is Real" in p for p in problems)
    assert any("y is a" in p and "output" in p for p in problems)


# --- FMUs from other tools: what the check refuses, naming the FMU and the variable --------------------------
def fmus_system(paths: dict, extra: str = "", step: float = 0.1) -> str:
    tables = "".join(f'[fmus.{name}]\nfmu = "{path}"\n' for name, path in paths.items())
    return f"[system]\nstep = {step}\nstop_time = 1.0\n{tables}{extra}"


@pytest.mark.parametrize("interfaces, expected", [
    (("ModelExchange",), "(model exchange only)"),
    (("ScheduledExecution",), "(scheduled execution only)"),
    (("ModelExchange", "ScheduledExecution"), "(model exchange and scheduled execution only)"),
])
def test_an_fmu_without_co_simulation_says_which_interfaces_it_has(tmp_path, interfaces, expected):
    fmu = description_fmu(tmp_path / "m.fmu", [("y", "output", "Float64", None)], fmi_version="3.0",
                          interfaces=interfaces)
    problems = problems_of(tmp_path, fmus_system({"m": fmu}))
    assert any(p.startswith("fmus.m: m.fmu has no co-simulation interface " + expected) for p in problems), problems


def test_an_fmu_without_a_binary_for_this_platform_is_refused_naming_the_platforms_it_has(tmp_path, capsys):
    fmu = description_fmu(tmp_path / "w.fmu", [("y", "output", "Real", None)], binaries=("win64", "darwin64"),
                          sources=True)
    problems = problems_of(tmp_path, fmus_system({"w": fmu}))
    assert any("fmus.w: w.fmu has no binary for this platform (linux64: binaries/linux64/w.so is missing); it "
               "has binaries for darwin64, win64; it has sources/" in p for p in problems), problems
    bare = description_fmu(tmp_path / "bare.fmu", [("y", "output", "Float64", None)], fmi_version="3.0",
                           binaries=())
    assert any("x86_64-linux" in p and "it has no binaries" in p
               for p in problems_of(tmp_path, fmus_system({"bare": bare})))
    system = write(tmp_path, fmus_system({"w": fmu}), "w.toml")          # flexsat run: refused before running
    assert main(["run", str(system), "--out", str(tmp_path / "out")]) == 2
    assert "no binary for this platform" in capsys.readouterr().err
    assert not (tmp_path / "out" / "results.csv").exists()


def test_a_string_connection_is_refused_as_not_exchanged_not_as_a_type_mismatch(tmp_path):
    a = description_fmu(tmp_path / "a.fmu", [("label", "output", "String", None)])
    b = description_fmu(tmp_path / "b.fmu", [("label", "input", "String", "x")])
    problems = problems_of(tmp_path, fmus_system({"a": a, "b": b}, conn("a.label", "b.label")))
    assert any("a.label is a String port; the master exchanges Real, Integer and Boolean ports only" in p
               for p in problems), problems
    assert not any("type mismatch" in p for p in problems)


ARRAY_VARIABLES = [("v", "output", "Float64", None, [3]), ("y", "output", "Float64", None),
                   ("w", "input", "Float64", "0 0", [2]), ("u", "input", "Float64", "0")]


@pytest.mark.parametrize("extra, expected", [
    (conn("a.v", "b.u"), "a.v is an array variable (3, FMI 3 dimensions)"),
    (conn("a.y", "b.w"), "b.w is an array variable (2, FMI 3 dimensions)"),
    (conn("a", "b"), "a.v is an array variable"),                  # by name: a.v -> b.v would be arrays
    ('[record]\nvariables = ["a.v"]', "record.variables: a.v is an array variable"),
    ('[rollback]\nmax_change = { "a.v" = 1.0 }', "rollback.max_change: a.v is an array variable"),
])
def test_fmi3_array_variables_are_refused_at_the_check_naming_the_variable(tmp_path, extra, expected):
    a = description_fmu(tmp_path / "a.fmu", ARRAY_VARIABLES, fmi_version="3.0")
    b = description_fmu(tmp_path / "b.fmu", [("v", "input", "Float64", "0 0 0", [3])] + ARRAY_VARIABLES[2:],
                        fmi_version="3.0")
    problems = problems_of(tmp_path, fmus_system({"a": a, "b": b}, extra))
    assert any(expected in p for p in problems), problems


def test_unconnected_array_ports_are_left_out_of_the_record_with_a_warning(tmp_path):
    a = description_fmu(tmp_path / "a.fmu", ARRAY_VARIABLES, fmi_version="3.0")
    text = fmus_system({"a": a})
    checked = check_system(parse_system(text, write(tmp_path, text)))
    assert [p.name for p in checked.record] == ["a.y"]
    assert any("FMU 'a': array ports v (3), w (2)" in w and "neither connected nor recorded" in w
               for w in checked.warnings), checked.warnings


@pytest.mark.parametrize("fixed, refinements, expected", [
    (0.025, 2, None),              # 0.1 s = 4 x 0.025 s: two halvings land on the FMU's grid
    (0.025, 3, "cannot help beyond 2 halving(s): FMU 'a' takes only multiples of its fixedInternalStepSize "
               "0.025 s (the step 0.1 s is 4 of them); set max_refinements = 2"),
    (0.1 / 3, 1, "beyond 0 halving(s)"),
    (0.1 / 3, 0, None),
])
def test_halving_respects_the_fixed_internal_step_and_says_when_it_cannot_help(tmp_path, fixed, refinements,
                                                                               expected):
    a = description_fmu(tmp_path / "a.fmu", [("y", "output", "Float64", None)], fmi_version="3.0",
                        cosim_attributes=f'fixedInternalStepSize="{fixed!r}"')
    text = fmus_system({"a": a}, f"[rollback]\nenabled = true\nmax_refinements = {refinements}\n")
    if expected is None:
        check_system(parse_system(text, write(tmp_path, text)))
    else:
        assert any(expected in p for p in problems_of(tmp_path, text))


# --- our FMUs ----------------------------------------------------------------------------------------------
PD_ROM = """
[system]
step = 0.01
stop_time = {stop}
order = "gauss-seidel"
sequence = ["ctrl", "plant"]
[fmus.plant]
fmu = "rom_plant"
parameters = {{ seed = 3 }}
[fmus.ctrl]
fmu = "pd_controller"
[[connections]]
from = "plant"
to = "ctrl"
[[connections]]
from = "ctrl"
to = "plant"
[[scenario.sources]]
kind = "impulse"
to = "plant.beam1.force1"
amplitude = 10.0
start = 0.02
duration = 0.01
"""


def test_rom_and_pd_fmus_reproduce_the_in_process_closed_loop(tmp_path, fmu_cache, params):
    """Gauss-Seidel with the controller first is exactly controllers.closed_loop.simulate (same seed)."""
    result, rec = run_text(tmp_path, PD_ROM.format(stop=0.3), fmu_cache)
    assert result.status == "completed", result.message
    impulse = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.02, duration=0.01)])
    tr = simulate(ROMPlant(params, seed=3), PDController(params), 0.3, 0.01, impulse)
    for name in ("beam1.tip_deflection", "beam1.pzt1.sensor", "hub.rate_x"):
        assert np.allclose(rec.signal(f"plant.{name}"), tr.output(name), rtol=1e-12, atol=1e-15), name
    assert np.allclose(rec.signal("ctrl.beam1.pzt1.voltage")[1:], tr.command("beam1.pzt1.voltage")[:-1],
                       rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(rec.signal("plant.beam1.tip_deflection"))) > 1e-4


def test_flexsat_run_end_to_end_with_open_loop_twin(tmp_path, fmu_cache, capsys):
    plant_only = PD_ROM.format(stop=0.2).split("[fmus.ctrl]")[0].replace('sequence = ["ctrl", "plant"]', "")
    write(tmp_path, plant_only + PD_ROM[PD_ROM.index("[[scenario.sources]]"):], "twin.toml")
    system = write(tmp_path, PD_ROM.format(stop=0.2) + '[metrics]\nopen_loop = "twin.toml"\n')
    out = tmp_path / "run"
    assert main(["run", str(system), "--out", str(out), "--fmu-cache", str(fmu_cache)]) == 0
    printed = capsys.readouterr().out
    assert "RMS reduction vs open loop" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["result"]["status"] == "completed" and summary["result"]["steps"] == 20
    tip = summary["metrics"]["tip"]["plant.beam1.tip_deflection"]
    time, signals = load_results(out)
    _, open_loop = load_results(out / "open_loop")
    x = signals["plant.beam1.tip_deflection"]
    assert tip["rms_m"] == pytest.approx(metrics.rms(x))
    assert tip["reduction_rms_percent"] == pytest.approx(
        100 * (1 - metrics.rms(x) / metrics.rms(open_loop["plant.beam1.tip_deflection"])))
    assert "control" in summary["metrics"] and "attitude" in summary["metrics"]
    mat = loadmat(out / "results.mat")
    meta = json.loads(str(mat["metadata_json"][0]))
    assert "rom_plant" in meta["system_toml"] and meta["seeds"]["fmu_parameters"]["plant.seed"] == 3
    assert meta["versions"]["fmpy"] != "not installed"
    assert mat["values"].shape == (21, len(signals))


def test_flexsat_run_exit_codes(tmp_path, fmus, capsys):
    bad_file = write(tmp_path, "[system]\nstep = 0.1\n", "bad.toml")
    assert main(["run", str(bad_file), "--out", str(tmp_path / "o1")]) == 2
    assert "system.stop_time: expected a finite number, found nothing" in capsys.readouterr().err
    failing = write(tmp_path, f"[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.bad]\nfmu = \"{fmus['mt_nan']}\"\n"
                              "parameters = { n_bad = 3 }\n", "nan.toml")
    assert main(["run", str(failing), "--out", str(tmp_path / "o2")]) == 3     # could not complete
    err = capsys.readouterr().err
    assert "step 3" in err and "'bad'" in err and "'y'" in err
    assert json.loads((tmp_path / "o2" / "summary.json").read_text())["result"]["steps"] == 2


def test_example_scenarios_pass_the_checks(fmu_cache):
    from pathlib import Path
    from flexsat.cosim.system import load_system
    folder = Path(__file__).resolve().parent.parent / "scenarios"
    files = sorted(folder.glob("*.toml"))
    assert len(files) >= 6
    for f in files:
        check_system(load_system(f), fmu_cache)


# --- an FMU not made by pythonfmu (tests/cfmu, C) --------------------------------------------------------------
def amplifier_response(u, h, gain, wn, zeta, limit):
    """The C FMU's filter x'' = wn^2 (k u - x) - 2 zeta wn x', u held per step, exactly (ZOH), y = clamp(x)."""
    from scipy.signal import cont2discrete
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    B = np.array([[0.0], [wn**2 * gain]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), h)
    x, y = np.zeros(2), [0.0]
    for value in u[1:]:
        x = Ad @ x + Bd[:, 0] * value
        y.append(float(np.clip(x[0], -limit, limit)))
    return np.array(y)


def test_rom_pd_and_c_amplifier_fmus_couple(tmp_path, fmu_cache, c_fmu, params):
    """PD -> C amplifier -> ROM on PZT 1 of beam 1: the amplifier output is its exact filter response to the
    recorded PD command (RK4 inside the FMU, clamped at 60 V), and the plant receives exactly that output."""
    from flexsat.core import ports
    amp = c_fmu()
    commands = [p.name for p in ports.command_ports(params)]
    routed = "beam1.pzt1.voltage"
    conns = conn("ctrl." + routed, "amp.u") + conn("amp.y", "plant." + routed)
    conns += "".join(conn(f"ctrl.{c}", f"plant.{c}") for c in commands if c != routed)
    text = PD_ROM.format(stop=0.3).replace('sequence = ["ctrl", "plant"]', 'sequence = ["ctrl", "amp", "plant"]')
    text = text.split("[[connections]]")[0] + f"""
[fmus.amp]
fmu = "{amp}"
parameters = {{ gain = 1.0, limit = 60.0 }}
{conn("plant", "ctrl")}{conns}
[record]
variables = ["plant.*", "ctrl.*", "amp.*"]
""" + PD_ROM[PD_ROM.index("[[scenario.sources]]"):]
    result, rec = run_text(tmp_path, text, fmu_cache)
    assert result.status == "completed", result.message
    u = rec.signal("amp.u")
    assert np.array_equal(u[1:], rec.signal("ctrl." + routed)[1:])
    expected = amplifier_response(u, 0.01, 1.0, 314.15926535897932, 0.7, 60.0)
    assert np.max(np.abs(u)) > 10.0 and np.max(np.abs(expected)) == 60.0      # the limit is reached
    assert np.allclose(rec.signal("amp.y"), expected, rtol=0, atol=1e-4)
    # Gauss-Seidel: the plant steps after the amplifier and holds its output at the end of the same step.
    assert np.array_equal(rec.signal("plant." + routed)[1:], rec.signal("amp.y")[1:])


def amp_system(amp, step: float, stop: float) -> str:
    """The C amplifier alone, driven by a 1 V 20 Hz sine."""
    return f"""
[system]
step = {step}
stop_time = {stop}
[fmus.amp]
fmu = "{amp}"
[[scenario.sources]]
kind = "sine"
to = "amp.u"
amplitude = 1.0
frequency = 20.0
"""


def test_c_fmu_with_fixed_step_no_state_and_late_outputs(tmp_path, c_fmu):
    amp = c_fmu(fixed_step=True, state=False, outputs_after_first_step=True)
    text = amp_system(amp, step=0.001, stop=0.05)
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed", result.message
    assert any("amp" in n and "before its first step" in n for n in result.notes)
    expected = amplifier_response(rec.signal("amp.u"), 0.001, 1.0, 314.15926535897932, 0.7, 100.0)
    assert np.allclose(rec.signal("amp.y"), expected, atol=1e-6)
    problems = problems_of(tmp_path, text + "[rollback]\nenabled = true\n")
    assert any("cannot get and set its state" in p for p in problems)
    assert any("needs a fixed step" in p for p in problems)


def test_sources_on_one_port_add_and_are_held_over_each_step(tmp_path, fmus):
    """Two impulses on plant.u overlap on [0.2, 0.3): the input is their sum, evaluated at each step start."""
    text = f"""
[system]
step = 0.1
stop_time = 0.5
[fmus.plant]
fmu = "{fmus['mt_lag']}"
[[scenario.sources]]
kind = "impulse"
to = "plant.u"
amplitude = 5.0
start = 0.1
duration = 0.2
[[scenario.sources]]
kind = "impulse"
to = "plant.u"
amplitude = 7.0
start = 0.2
duration = 0.2
"""
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed"
    # Row k holds the input held over [t_{k-1}, t_k): row 2 is u(0.1) = 5, row 3 is u(0.2) = 12, ...
    assert np.array_equal(rec.signal("plant.u"), [0.0, 0.0, 5.0, 12.0, 7.0, 0.0])
    x, expected = 1.0, [1.0]
    for u in [0.0, 5.0, 12.0, 7.0, 0.0]:
        x = math.exp(-0.2) * x + (1 - math.exp(-0.2)) / 2.0 * u
        expected.append(x)
    assert np.allclose(rec.signal("plant.y"), expected, rtol=1e-14)


# --- FMI 3.0 ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmi3_lag(tmp_path_factory):
    from tests.fmi3lag.build import build_fmi3_lag
    return build_fmi3_lag(tmp_path_factory.mktemp("fmi3"))


@pytest.mark.parametrize("rollback", [False, True])
def test_fmi3_plant_with_fmi2_controller(tmp_path, fmus, fmi3_lag, rollback):
    """The FMI 3 C lag (Float64 ports, FMU3Slave) in a loop with the FMI 2 pythonfmu gain: the Gauss-Seidel
    recurrence of test_stepping_orders; with rollback and a max_change bound, the first step is redone as two
    halves through fmi3Get/SetFMUState (the fine recurrence, as in test_max_change_...)."""
    text = loop_system(fmus, "gauss-seidel", stop=0.1 if rollback else 1.0).replace(
        f'fmu = "{fmus["mt_lag"]}"', f'fmu = "{fmi3_lag}"').replace("{ a = 2.0, b = 1.0, x0 = 1.0 }",
                                                                  "{ a = 2.0, x0 = 1.0 }")
    if rollback:
        text += '[rollback]\nenabled = true\nmax_refinements = 1\nmax_change = { "plant.y" = 0.3 }'
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed", result.message
    h = 0.05 if rollback else 0.1
    factor = math.exp(-2 * h) - 3 * (1 - math.exp(-2 * h)) / 2
    if rollback:
        assert result.rejections == 1
        assert rec.signal("plant.y")[-1] == pytest.approx(factor**2, abs=1e-14)
    else:
        assert np.allclose(rec.signal("plant.y"), factor ** np.arange(11), rtol=0, atol=1e-14)


# --- recorder and progress bar ---------------------------------------------------------------------------------
def test_recorder_streams_rows_to_disk_before_the_end(tmp_path):
    rec = Recorder(tmp_path, ["a.x", "b.y"], ["m", ""], 3, {"system_toml": "x"}, flush_interval=0.0)
    rec.write(0.0, np.array([1.0, 2.0]))
    rec.write(0.1, np.array([np.nan, np.inf]))
    on_disk = (tmp_path / "results.csv").read_text().splitlines()      # before close
    assert on_disk == ["time,a.x,b.y", "0.0,1.0,2.0", "0.1,nan,inf"]
    rec.close({"status": "failed"})
    mat = loadmat(tmp_path / "results.mat")
    assert mat["values"].shape == (2, 2) and list(mat["names"][0]) == ["a.x", "b.y"]
    assert mat["signals"]["a_x"][0, 0].ravel()[0] == 1.0


def test_results_mat_has_columns_like_time_exact_integers_and_metadata_as_structs(tmp_path):
    """[r.time, r.signals.a_x] must concatenate in MATLAB (n x 1 each); metadata fields are structs, not JSON
    text; an Int64 signal keeps 9007199254740993 (float64 would give ...992)."""
    meta = {"versions": {"numpy": "2.0"}, "seeds": {"scenario": 1, "fmu_parameters": {"plant.seed": 3}},
            "warnings": ["w1", "w2"], "step": 0.1}
    rec = Recorder(tmp_path, ["a.x", "b.n"], ["m", ""], 3, meta, types=["Real", "Int64"])
    rec.write(0.0, np.array([1.0, 0.0]), [9007199254740993])
    rec.write(0.1, np.array([2.0, 0.0]), [-(2**63)])
    rec.close({"status": "completed", "failure": None})
    mat = loadmat(tmp_path / "results.mat")
    x, n = mat["signals"]["a_x"][0, 0], mat["signals"]["b_n"][0, 0]
    assert x.shape == n.shape == mat["time"].shape == (2, 1)
    assert np.hstack([mat["time"], x]).tolist() == [[0.0, 1.0], [0.1, 2.0]]
    assert n.dtype == np.int64 and n[:, 0].tolist() == [9007199254740993, -(2**63)]
    m = loadmat(tmp_path / "results.mat", simplify_cells=True)["metadata"]
    assert m["versions"] == {"numpy": "2.0"} and m["seeds"]["fmu_parameters"] == {"plant_seed": 3}
    assert list(m["warnings"]) == ["w1", "w2"] and m["step"] == 0.1
    assert m["status"]["status"] == "completed" and m["status"]["failure"].size == 0
    assert mat["metadata"].dtype.names == ("versions", "seeds", "warnings", "step", "status")
    assert (tmp_path / "results.csv").read_text().splitlines()[1:] == ["0.0,1.0,9007199254740993",
                                                                       f"0.1,2.0,{-(2**63)}"]


@pytest.mark.skipif(shutil.which("octave-cli") is None, reason="Octave is not installed (apt-get install octave)")
def test_results_mat_is_what_a_matlab_user_expects_in_octave(tmp_path):
    """What a MATLAB user types works in Octave: [r.time, r.signals.x] concatenates, integers keep their class
    and digits, metadata fields are structs reached with dots, jsondecode reads metadata_json."""
    meta = {"versions": {"numpy": "2.0"}, "seeds": {"fmu_parameters": {"plant.seed": 3}}, "warnings": ["w1"]}
    rec = Recorder(tmp_path, ["a.x", "b.n", "b.u"], ["m", "", ""], 3, meta, types=["Real", "Int64", "UInt64"])
    rec.write(0.0, np.array([1.0, 0.0, 0.0]), [INT64_MAX, UINT64_MAX])
    rec.write(0.1, np.array([2.0, 0.0, 0.0]), [2**53 + 1, 0])
    rec.close({"status": "completed", "ended_by": {"fmu": "b", "reached": None}})
    script = f"""
r = load('{tmp_path / "results.mat"}');
m = [r.time, r.signals.a_x]; printf('%d %d %g\\n', size(m), m(2, 2));
printf('%s %s %d %u %d\\n', class(r.signals.b_n), class(r.signals.b_u), r.signals.b_n(1), r.signals.b_u(1), r.signals.b_n(2));
printf('%s %d %s %s %s %d\\n', r.metadata.versions.numpy, r.metadata.seeds.fmu_parameters.plant_seed, r.metadata.warnings{{1}}, r.metadata.status.status, r.metadata.status.ended_by.fmu, isempty(r.metadata.status.ended_by.reached));
j = jsondecode(r.metadata_json); printf('%d\\n', j.seeds.fmu_parameters.plant_seed);
"""
    done = subprocess.run(["octave-cli", "--no-gui", "-q", "--eval", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:4] == ["2 2 2", f"int64 uint64 {INT64_MAX} {UINT64_MAX} {2**53 + 1}",
                                           "2.0 3 w1 completed b 1", "3"]


def test_progress_bar_draws_only_on_a_terminal():
    import io
    from flexsat.app.commands.common import ProgressBar

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term, pipe = Terminal(), io.StringIO()
    for stream in (term, pipe):
        bar = ProgressBar("run", stream=stream, width=10)
        bar(5, 10)
        bar(10, 10)
        bar.close()
    assert term.getvalue().endswith("\r" + "run [##########] 10/10\n") and pipe.getvalue() == ""


# --- FMUs that end the simulation, 64-bit integers, get errors, fixed internal steps (tests/fmi3probe) ---------
@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    from tests.fmi3probe.build import build_probe
    folder = tmp_path_factory.mktemp("probes")
    return {"probe": build_probe(folder), "fixed": build_probe(folder, fixed_step=0.025)}


INT64_MAX, UINT64_MAX = 2**63 - 1, 2**64 - 1


def probe_system(probes, extra="", step=0.01, stop=0.1, parameters="", kind="probe"):
    return f"""
[system]
step = {step}
stop_time = {stop}
[fmus.p]
fmu = "{probes[kind]}"
parameters = {{ {parameters} }}
{extra}"""


@pytest.mark.parametrize("rollback", [False, True])
def test_an_fmi2_fmu_that_ends_the_simulation_ends_the_run_as_completed(tmp_path, c_fmu, rollback):
    """fmi2DoStep returns discard from t = 0.05 and fmi2Terminated is true: the run is completed at 0.05 with
    rows 0..5 (the filter's exact response), not failed, and with rollback not retried by halving."""
    amp = c_fmu(terminate_at=0.055)
    text = amp_system(amp, step=0.01, stop=0.1) + f"[rollback]\nenabled = {str(rollback).lower()}\n"
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed" and result.ok and result.rejections == 0
    assert result.steps == 5 and result.time == pytest.approx(0.05) and rec.rows == 6
    end = result.ended_by
    assert (end.fmu, end.time, end.reached) == ("amp", result.time, pytest.approx(0.05))
    assert "fmi2Terminated" in end.reason and "ended the simulation at t = 0.05" in result.message
    expected = amplifier_response(rec.signal("amp.u"), 0.01, 1.0, 314.15926535897932, 0.7, 100.0)
    assert np.allclose(rec.signal("amp.y"), expected, atol=1e-6)


def test_flexsat_run_writes_why_an_fmu_ended_the_run_in_summary_json(tmp_path, c_fmu):
    amp = c_fmu(terminate_at=0.0301)
    system = write(tmp_path, f'[system]\nstep = 0.01\nstop_time = 0.1\n[fmus.amp]\nfmu = "{amp}"\n')
    assert main(["run", str(system), "--out", str(tmp_path / "out")]) == 0
    result = json.loads((tmp_path / "out" / "summary.json").read_text())["result"]
    assert result["status"] == "completed" and result["steps"] == 3
    assert result["ended_by"]["fmu"] == "amp" and "fmi2Terminated" in result["ended_by"]["reason"]
    assert len(load_results(tmp_path / "out")[0]) == 4


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_an_fmi3_fmu_that_completes_its_last_step_and_ends_the_simulation(tmp_path, probes, fmus, order):
    """terminateSimulation with fmi3OK at the step 0.05 -> 0.06: the FMU after it in the sequence (the lag)
    completes that step too, and the run ends with the row at 0.06 consistent (the lag's exact response)."""
    text = probe_system(probes, f'[fmus.lag]\nfmu = "{fmus["mt_lag"]}"\n', parameters="end_time = 0.055")
    text = text.replace("[system]\n", f'[system]\norder = "{order}"\n')
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed" and result.steps == 6 and rec.rows == 7
    assert result.ended_by.fmu == "p" and "terminateSimulation" in result.ended_by.reason
    assert rec.time[-1] == pytest.approx(0.06) and rec.signal("p.x")[-1] == pytest.approx(0.06)
    assert np.allclose(rec.signal("lag.y"), np.exp(-2.0 * rec.time), rtol=1e-12)


@pytest.mark.parametrize("rollback", [False, True])
def test_an_fmi3_fmu_that_discards_and_ends_the_simulation_is_not_retried(tmp_path, probes, rollback):
    text = probe_system(probes, f"[rollback]\nenabled = {str(rollback).lower()}\n",
                        parameters="end_time = 0.055, end_mode = 1")
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed" and result.rejections == 0
    assert result.steps == 5 and rec.rows == 6 and result.ended_by.time == pytest.approx(0.05)
    assert "discard with terminateSimulation" in result.ended_by.reason
    assert rec.signal("p.steps").tolist() == [0, 1, 2, 3, 4, 5]


def test_int64_and_uint64_pass_and_are_recorded_exactly(tmp_path, probes):
    """a -> b by name (i_out -> i_in, u_out -> u_in), Gauss-Seidel: b.i_out(k) = a.i_out(k) - k =
    i0 - 2k, exactly; INT64_MAX, UINT64_MAX and 2^53 + 1 would all be rounded through float64."""
    for i0, parameters in ((INT64_MAX, ""), (2**53 + 1, "i_in = 9007199254740993")):
        text = probe_system(probes, f"""[fmus.b]
fmu = "{probes['probe']}"
[[connections]]
from = "p.i_out"
to = "b.i_in"
[[connections]]
from = "p.u_out"
to = "b.u_in"
""", parameters=parameters)
        result, rec = run_text(tmp_path / str(i0), text)
        assert result.status == "completed", result.message
        k = np.arange(11).tolist()
        assert rec.signal("p.i_out").tolist() == [i0 - j for j in k]
        assert rec.signal("b.i_in").tolist()[1:] == [i0 - j for j in k][1:]
        assert rec.signal("b.i_out").tolist() == [i0 - 2 * j for j in k]
        assert rec.signal("b.u_out").tolist() == [UINT64_MAX - 2 * j for j in k]
        assert rec.signal("b.u_out").dtype == np.uint64
        csv_row0 = (tmp_path / str(i0) / "out" / "results.csv").read_text().splitlines()[1].split(",")
        assert str(i0) in csv_row0 and str(UINT64_MAX) in csv_row0
        mat = loadmat(tmp_path / str(i0) / "out" / "results.mat")
        assert mat["signals"]["p_i_out"][0, 0][0, 0] == i0 and mat["signals"]["b_u_out"][0, 0][0, 0] == UINT64_MAX


def test_an_integer_that_does_not_fit_the_input_stops_the_run_naming_it(tmp_path, probes):
    text = probe_system(probes, f'[fmus.b]\nfmu = "{probes["probe"]}"\n{conn("p.i_out", "b.narrow")}')
    result, rec = run_text(tmp_path, text)
    assert result.status == "failed" and rec.rows == 0
    f = result.failure
    assert (f.step, f.fmu, f.variable) == (0, "b", "narrow")
    assert f"input narrow (Int32, -2147483648..2147483647) cannot hold {INT64_MAX}" in f.reason


def test_an_error_from_a_get_call_at_initialisation_stops_the_run_naming_the_call(tmp_path, probes):
    result, rec = run_text(tmp_path, probe_system(probes, parameters="get_error = 1"))
    assert result.status == "failed" and rec.rows == 0 and result.steps == 0
    assert result.failure.fmu == "p" and result.failure.step == 0
    assert "fmi3GetInt64 failed with status 3 (error)" in result.failure.reason
    assert result.message.startswith("initialisation: FMU 'p'")


def test_halving_lands_on_the_fixed_internal_step_of_an_fmi3_fmu(tmp_path, probes):
    """fixedInternalStepSize 0.025 s, steps longer than h_max = 0.03 s discarded: each 0.1 s step is redone as
    2 x 0.05 s (discarded again) then 4 x 0.025 s; every internal step lands on the FMU's grid (it errors
    otherwise). A third halving (0.0125 s) is refused at the check."""
    text = probe_system(probes, "[rollback]\nenabled = true\nmax_refinements = 2\n", step=0.1, stop=0.5,
                        parameters="h_max = 0.03", kind="fixed")
    result, rec = run_text(tmp_path, text)
    assert result.status == "completed", result.message
    assert result.rejections == 5 * (1 + 2)
    assert rec.signal("p.steps").tolist() == [0, 4, 8, 12, 16, 20]
    assert np.allclose(rec.signal("p.x"), rec.time, atol=1e-12)
    problems = problems_of(tmp_path, text.replace("max_refinements = 2", "max_refinements = 3"))
    assert any("cannot help beyond 2 halving(s): FMU 'p'" in p for p in problems), problems


@pytest.mark.parametrize("parameters, expected", [
    ("end_mode = 4294967296", "end_mode is Int32 (-2147483648..2147483647), 4294967296 does not fit"),
    ("u_in = -1", "u_in is UInt64 (0..18446744073709551615), -1 does not fit"),
])
def test_an_integer_start_value_that_does_not_fit_its_type_is_refused_at_the_check(tmp_path, probes, parameters,
                                                                                   expected):
    """ctypes would wrap it silently (u_in = -1 would become UINT64_MAX)."""
    problems = problems_of(tmp_path, probe_system(probes, parameters=parameters))
    assert any(p == f"fmus.p.parameters: {expected}" for p in problems), problems


# --- the compiled stepping loop (cosim/stepping.py) ---------------------------------------------------------------
def run_loops(tmp_path, text, fmu_dir=None):
    """The system run by the Python loop and by the compiled loop: [(master, result, recorder)] in that order."""
    runs = [run_master(tmp_path / folder, text, fmu_dir, compiled)
            for folder, compiled in (("python", False), ("compiled", None))]
    assert runs[0][0].loop is None and runs[1][0].loop is not None
    return runs


def chained_amps(amp, order: str, stop: float, extra: str = "") -> str:
    """Two C amplifiers in a chain (amp_system's into a second one): 600 steps of 1 ms are two full chunks and
    a part of the compiled loop; `extra` goes into [fmus.a]."""
    text = amp_system(amp, step=0.001, stop=stop).replace("[fmus.amp]", "[fmus.a]").replace("amp.u", "a.u")
    text = text.replace("[system]\n", f'[system]\norder = "{order}"\nsequence = ["a", "b"]\n')
    text = text.replace(f'fmu = "{amp}"\n', f'fmu = "{amp}"\n{extra}\n')
    return text + f'[fmus.b]\nfmu = "{amp}"\n' + conn("a.y", "b.u")


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_the_compiled_loop_gives_the_python_loops_rows(tmp_path, c_fmu, order):
    (_, slow, rec_slow), (_, fast, rec_fast) = run_loops(tmp_path, chained_amps(c_fmu(), order, 0.6))
    assert slow.status == fast.status == "completed" and slow.steps == fast.steps == 600
    assert slow.message == fast.message and slow.notes == fast.notes
    assert np.array_equal(rec_slow.data, rec_fast.data)
    assert np.abs(rec_fast.signal("b.y")).max() > 0.1
    for name in ("results.csv",):
        assert (tmp_path / "python" / "out" / name).read_bytes() == (tmp_path / "compiled" / "out" / name).read_bytes()


def test_an_infinite_output_on_the_compiled_loop_fails_as_on_the_python_loop(tmp_path, c_fmu):
    """An unbounded amplifier (limit = inf) with gain 1e308 driven by 1e308: its state overflows to inf - inf; both
    loops stop at the same step naming the FMU, the variable and the value, with the rows before it on disk."""
    text = chained_amps(c_fmu(), "gauss-seidel", 0.6, "parameters = { gain = 1e308, limit = inf }")
    text = text.replace("amplitude = 1.0", "amplitude = 1e308")
    (_, slow, rec_slow), (_, fast, rec_fast) = run_loops(tmp_path, text)
    assert slow.status == fast.status == "failed"
    assert slow.failure == fast.failure and slow.steps == fast.steps and slow.message == fast.message
    assert (fast.failure.fmu, fast.failure.variable, fast.failure.step) == ("a", "y", 2)
    assert fast.failure.reason == "output is nan at t = 0.002 s"
    assert rec_slow.rows == rec_fast.rows == fast.steps + 1
    assert np.array_equal(rec_slow.data[:rec_slow.rows], rec_fast.data[:rec_fast.rows])
    assert len(load_results(tmp_path / "compiled" / "out")[0]) == fast.steps + 1


def test_an_fmu_error_on_the_compiled_loop_fails_as_on_the_python_loop(tmp_path):
    """The C ROM plant hit by a 1e300 N impulse at 0.1 s: its state overflows and fmi2DoStep returns an error;
    both loops name the FMU and the call at step 11 and keep rows 0..10."""
    from flexsat.fmus.c.catalog import build_c
    plant = build_c("rom_plant", tmp_path / "fmus")
    text = (f'[system]\nstep = 0.01\nstop_time = 3.0\n[fmus.plant]\nfmu = "{plant}"\n[[scenario.sources]]\n'
            'kind = "impulse"\nto = "plant.beam1.force1"\namplitude = 1e300\n')
    (_, slow, rec_slow), (_, fast, rec_fast) = run_loops(tmp_path, text)
    assert slow.status == fast.status == "failed" and slow.failure == fast.failure
    assert (fast.failure.fmu, fast.failure.step, fast.steps) == ("plant", 11, 10)
    assert "fmi2DoStep" in fast.failure.reason
    assert rec_fast.rows == 11 and np.array_equal(rec_slow.data[:11], rec_fast.data[:11])


def test_a_progress_callback_interrupt_on_the_compiled_loop_keeps_every_row_so_far(tmp_path, c_fmu):
    desc = parse_system(chained_amps(c_fmu(), "gauss-seidel", 2.0), write(tmp_path, "x"))
    checked = check_system(desc)
    recorder = Recorder.for_ports(tmp_path / "out", checked.record, desc.n_steps + 1, {})
    calls = []

    def progress(k, n):
        calls.append(k)
        if k > 600:
            raise KeyboardInterrupt

    result = Master(checked, recorder, progress).run()
    recorder.close(result.to_dict())
    assert calls == [256, 512, 768] and result.failure.reason == "interrupted by the user"
    assert recorder.rows == 769 and len(load_results(tmp_path / "out")[0]) == 769


@pytest.mark.parametrize("compiler", ["gcc", "x86_64-w64-mingw32-gcc"])
def test_the_compiled_loop_compiles_warning_free(tmp_path, compiler):
    from flexsat.cosim import stepping
    from flexsat.fmus.c import build as cbuild
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    for level in ("-O0", "-O2", "-O3"):
        done = subprocess.run([compiler, "-std=c99", level, *cbuild.WARNINGS, "-c", str(stepping.SOURCE), "-o",
                               str(tmp_path / "stepping.o")], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_the_compiled_loop_runs_clean_under_asan_and_ubsan(tmp_path):
    """tests/chost/stepping_host.c: the loop with two C test FMUs, both orders, a refused step and a non-finite
    output, under AddressSanitizer (leaks too) and UBSan; each case ends where it should."""
    from flexsat.cosim import stepping
    from flexsat.fmus.c import build as cbuild
    from flexsat.fmus.c.build import FMI_HEADERS
    from tests.cfmu.build import SOURCE as CFMU_SOURCE
    exe, host = tmp_path / "stepping_host", Path(__file__).parent / "chost" / "stepping_host.c"
    subprocess.run(["gcc", "-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    "-fno-omit-frame-pointer", *cbuild.WARNINGS, '-DCFMU_GUID="stepping-host"', f"-I{FMI_HEADERS}",
                    f"-I{stepping.SOURCE.parent}", "-o", str(exe), str(host), str(CFMU_SOURCE), "-lm"], check=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=1"))
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
    assert done.stdout.split("\n")[:4] == ["ok gauss-seidel 300 0", "ok jacobi 300 0", "ok jump 100 2",
                                           "ok overflow 1 4"]
