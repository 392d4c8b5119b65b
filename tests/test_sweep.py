"""Sweeps (cosim/sweep/, app/commands/sweep.py): the sweep file, the case table, the case documents, and the
cases on Dask: a LocalCluster of 2 processes against 1, a real `dask scheduler` / `dask worker` pair, a worker
killed mid-sweep, --resume after an interruption, a case whose FMU raises. The ROM + PD system of
scenarios/pd_rom_impulse.toml with short stop times."""
from __future__ import annotations

import hashlib
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from flexsat.cosim.resolve import cache_dir, cache_key
from flexsat.cosim.runner import run_system
from flexsat.cosim.sweep import results
from flexsat.cosim.sweep.plan import make_plan, write_case_files
from flexsat.cosim.sweep.sampling import case_table, inverse_cdf, unit_table
from flexsat.cosim.sweep.spec import Draw, SweepFileError, parse_sweep

ROOT = Path(__file__).resolve().parent.parent
ISSUE_VARY = """
[sweep.vary]
"plant.params.beams[*].youngs_modulus" = { factor = { uniform = [0.8, 1.2] } }
"scenario.sources[1].amplitude" = { values = [5.0, 10.0, 20.0] }
"""


def short_system(folder: Path, stop_time: float) -> Path:
    """pd_rom_impulse.toml and its open-loop twin in `folder`, cut to `stop_time` seconds."""
    for name in ("pd_rom_impulse.toml", "open_loop_impulse.toml"):
        text = (ROOT / "scenarios" / name).read_text()
        (folder / name).write_text(re.sub(r"stop_time = [0-9.]+", f"stop_time = {stop_time}", text))
    return folder / "pd_rom_impulse.toml"


def sweep_file(folder: Path, body: str, samples: int = 2, seed: int = 1, stop_time: float = 0.5,
               extra: str = "") -> Path:
    short_system(folder, stop_time)
    path = folder / "sweep.toml"
    path.write_text(f'[sweep]\nsystem = "pd_rom_impulse.toml"\nsamples = {samples}\nseed = {seed}\n{extra}\n'
                    + body)
    return path


def table_without_timing(folder: Path) -> list[dict]:
    header, rows = results.read_table(folder / "cases.csv")
    return [{k: v for k, v in row.items() if k not in ("wall_time_s", "worker")} for row in rows]


# --- the sweep file ---------------------------------------------------------------------------------------------
def test_the_issue_example_parses_as_written():
    text = '[sweep]\nsystem = "scenarios/pd_rom_impulse.toml"\nsamples = 8\nseed = 1\n' + ISSUE_VARY
    spec = parse_sweep(text, ROOT / "sweep.toml")
    assert spec.systems == [ROOT / "scenarios" / "pd_rom_impulse.toml"]
    assert (spec.samples, spec.seed, spec.method) == (8, 1, "monte-carlo")
    stiffness, amplitude = spec.variations
    assert stiffness.factor and stiffness.draw == Draw("uniform", (0.8, 1.2))
    assert stiffness.column == "plant.params.beams[*].youngs_modulus:factor"
    assert not amplitude.factor and amplitude.draw.is_grid and amplitude.draw.args == (5.0, 10.0, 20.0)


def test_every_problem_of_a_sweep_file_is_named_together(tmp_path):
    text = """
[sweep]
system = "missing.toml"
samples = 0
method = "sobol"
colour = "red"
[sweep.vary]
"a.x" = { uniform = [2.0, 1.0] }
"a.y" = { normal = [1.0, -0.1] }
"a.z" = { factor = { log_uniform = [0.0, 1.0] } }
"a.w" = { values = [] }
"a.v" = { uniform = [0.0, 1.0], truncate = [0.0, 1.0] }
"a.t" = { normal = [1.0, 0.1], truncate = [5.0, inf] }
"a.s" = { uniform = [0.0, 1.0], normal = [0.0, 1.0] }
"""
    with pytest.raises(SweepFileError) as err:
        parse_sweep(text, tmp_path / "s.toml")
    message = str(err.value)
    assert message.startswith(f"{tmp_path / 's.toml'}: 11 problems in the sweep file")
    for culprit in ("sweep.system: expected a system file", "sweep.samples: expected an integer >= 1",
                    "sweep.method: expected one of 'monte-carlo'", "sweep.colour: expected one of the keys",
                    'vary."a.x".uniform: expected [low, high] with low < high, found [2.0, 1.0]',
                    'vary."a.y".normal: expected [mean, std] with std > 0',
                    'vary."a.z".factor.log_uniform: expected [low, high] with low > 0',
                    'vary."a.w".values: expected a list of at least 1', 'vary."a.v".truncate',
                    'vary."a.t".truncate: expected bounds that leave some probability', 'vary."a.s": expected exactly one'):
        assert culprit in message, culprit


def test_a_truncated_normal_accepts_infinite_bounds(tmp_path):
    (tmp_path / "s.toml").write_text("")
    spec = parse_sweep('[sweep]\nsystem = "s.toml"\n[sweep.vary]\n'
                       '"a.x" = { factor = { normal = [1.0, 0.1], truncate = [0.0, inf] } }\n', tmp_path / "w.toml")
    assert spec.variations[0].draw == Draw("normal", (1.0, 0.1), (0.0, math.inf)) and spec.variations[0].factor


# --- sampling ---------------------------------------------------------------------------------------------------
def test_draws_follow_their_distributions():
    u = unit_table(4000, 1, seed=3, method="monte-carlo")[:, 0]
    x = inverse_cdf(Draw("uniform", (0.8, 1.2)), u)
    assert x.min() >= 0.8 and x.max() <= 1.2 and abs(x.mean() - 1.0) < 0.01
    logs = np.log(inverse_cdf(Draw("log_uniform", (1e-3, 1e1)), u))
    assert stats.kstest(logs, stats.uniform(np.log(1e-3), np.log(1e4)).cdf).pvalue > 1e-3
    lo, hi = 0.9, 1.3
    z = inverse_cdf(Draw("normal", (1.0, 0.1), (lo, hi)), u)
    assert z.min() >= lo and z.max() <= hi
    exact = stats.truncnorm((lo - 1.0) / 0.1, (hi - 1.0) / 0.1, loc=1.0, scale=0.1)
    assert abs(z.mean() - exact.mean()) < 4 * exact.std() / np.sqrt(z.size)
    assert stats.kstest(z, exact.cdf).pvalue > 1e-3


def test_latin_hypercube_puts_one_point_in_each_stratum_of_each_axis():
    n = 16
    u = unit_table(n, 3, seed=5, method="latin-hypercube")
    for j in range(3):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_case_table_is_grid_times_samples_with_common_draws_and_fixed_seeds(tmp_path):
    (tmp_path / "s.toml").write_text("")
    spec = parse_sweep('[sweep]\nsystem = "s.toml"\nsamples = 4\nseed = 7\n' + ISSUE_VARY, tmp_path / "w.toml")
    cases = case_table(spec)
    assert len(cases) == 3 * 4 and [c.id for c in cases] == list(range(12))
    column = "plant.params.beams[*].youngs_modulus:factor"
    by_point = [[c.values[column] for c in cases if c.grid_point == g] for g in range(3)]
    assert by_point[0] == by_point[1] == by_point[2]                     # common random numbers
    assert [c.values["scenario.sources[1].amplitude"] for c in cases[::4]] == [5.0, 10.0, 20.0]
    assert len({c.seed for c in cases}) == 4 and case_table(spec) == cases
    spec.seed = 8
    assert [c.values[column] for c in case_table(spec)] != [c.values[column] for c in cases]


# --- binding to the system files --------------------------------------------------------------------------------
def test_plan_sets_both_beams_from_their_nominal_in_the_system_and_its_twin(tmp_path):
    plan = make_plan(sweep_file(tmp_path, ISSUE_VARY, samples=2))
    assert len(plan.cases) == 6
    case = plan.cases[5]
    factor = case.values["plant.params.beams[*].youngs_modulus:factor"]
    main, twin = plan.documents(case)
    for doc in (main, twin):
        parameters = doc["fmus"]["plant"]["parameters"]
        assert parameters["params.beams[1].youngs_modulus"] == parameters["params.beams[2].youngs_modulus"] \
            == pytest.approx(69e9 * factor, rel=1e-15)
        assert "params.beams[1].patches[1].youngs_modulus" not in parameters
        assert doc["scenario"]["sources"][0]["amplitude"] == 20.0
        assert doc["scenario"]["seed"] == case.seed
    assert main["metrics"]["open_loop"] == "open_loop.toml" and main["fmus"]["plant"]["fmu"] == "rom_plant"
    key = {name: cache_key(name) for name in ("pd_controller", "rom_plant")}   # resolve.py's cache key
    assert sorted(plan.shipment) == [f"{n}-{k}/{n}.fmu" for n, k in key.items()]
    rom = f"rom_plant-{key['rom_plant']}/rom_plant.fmu"
    assert plan.shipment[rom] == (cache_dir() / rom).read_bytes()


@pytest.mark.parametrize("vary, culprit", [
    ('"scenario.sources[2].amplitude" = { values = [1.0] }', "has 1 [[scenario.sources]] table"),
    ('"plant.params.beams[*].stiffness" = { values = [1.0] }', "no parameter matching"),
    ('"plant.seed" = { uniform = [1.0, 2.0] }', "integer variable takes a list of values"),
    ('"ghost.gain" = { values = [1.0] }', "matches nothing"),
    ('"scenario.sources[1].colour" = { values = [1.0] }', "no source has a field 'colour'"),
])
def test_a_key_that_does_not_fit_the_system_is_named_before_anything_runs(tmp_path, vary, culprit):
    with pytest.raises(SweepFileError) as err:
        make_plan(sweep_file(tmp_path, "[sweep.vary]\n" + vary))
    assert culprit in str(err.value)


def test_a_case_run_alone_reproduces_its_record(tmp_path):
    from flexsat.cosim.sweep.execution import case_tasks, run_case

    plan = make_plan(sweep_file(tmp_path, ISSUE_VARY, samples=1, extra='case_seeds = ["plant.seed"]'))
    case = plan.cases[2]
    rec = run_case(case_tasks(plan, [case], None)[0])
    assert rec["status"] == "ok", rec["error"]
    outcome = run_system(write_case_files(plan, case, tmp_path / "alone"), tmp_path / "alone" / "run")
    assert results.flatten_metrics(outcome.summary["metrics"]) == rec["metrics"]
    assert "reduction_rms_percent" in "".join(rec["metrics"])


# --- the results on disk ---------------------------------------------------------------------------------------
def _records():
    from flexsat.cosim.sweep.sampling import Case

    cases = [Case(k, 0, k, 0, {"a.x:factor": 1.0 + k / 10, "scenario.seed": k}, 100 + k) for k in range(3)]
    metrics = [{"tip.rms_m": 0.01, "tip.settling_time_s": math.inf}, {}, {"tip.rms_m": 0.03, "control.e": 2.0}]
    status = ["ok", "failed", "ok"]
    return [results.record(c, "pd", m, s, "" if s == "ok" else "boom, at step 3", 0.5, "w0")
            for c, m, s in zip(cases, metrics, status)]


def test_journal_survives_a_cut_last_line_and_the_table_lists_every_column(tmp_path):
    journal = results.Journal(tmp_path, "f1", {"sweep_file": "s.toml"}, resume=False)
    for rec in _records()[::-1]:
        journal.add(rec)
    with open(tmp_path / "cases.jsonl", "a") as f:
        f.write('{"case": 7, "sys')                        # a write cut by an interruption
    assert sorted(results.load_journal(tmp_path / "cases.jsonl")) == [0, 1, 2]
    journal.write_table()
    header, rows = results.read_table(tmp_path / "cases.csv")
    assert header == ["case", "system", "sample", "grid_point", "seed", "a.x:factor", "scenario.seed",
                      "control.e", "tip.rms_m", "tip.settling_time_s", "status", "error", "wall_time_s", "worker"]
    assert [r["case"] for r in rows] == [0.0, 1.0, 2.0] and rows[0]["tip.settling_time_s"] == math.inf
    assert math.isnan(rows[1]["tip.rms_m"]) and rows[1]["error"] == "boom, at step 3"
    with pytest.raises(ValueError, match="another sweep"):
        results.Journal(tmp_path, "f2", {}, resume=True)
    with pytest.raises(ValueError, match="--resume"):
        results.Journal(tmp_path, "f1", {}, resume=False)
    assert sorted(results.Journal(tmp_path, "f1", {}, resume=True).records) == [0, 1, 2]


def test_parquet_table_equals_the_csv_table(tmp_path):
    parquet = pytest.importorskip("pyarrow.parquet")
    records = {r["case"]: r for r in _records()}
    results.write_table(tmp_path, records)
    header, rows = results.read_table(tmp_path / "cases.csv")
    table = parquet.read_table(tmp_path / "cases.parquet").to_pylist()
    assert list(table[0]) == header
    for row, pq_row in zip(rows, table):
        for name in header:
            a, b = row[name], pq_row[name]
            assert (isinstance(a, float) and math.isnan(a) and math.isnan(b)) or a == b, name


# --- on Dask ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_workers():
    from flexsat.cosim.sweep.execution import connect

    with connect(workers=2) as client:
        yield client


def test_two_worker_processes_give_the_cases_of_one(tmp_path, two_workers):
    from flexsat.cosim.sweep.execution import connect, run_sweep

    plan = make_plan(sweep_file(tmp_path, ISSUE_VARY.replace("10.0, 20.0", "20.0"), samples=4, seed=3,
                                extra='method = "latin-hypercube"'))
    assert len(plan.cases) == 8
    two = run_sweep(plan, tmp_path / "two", two_workers)
    with connect(workers=1) as one_worker:
        one = run_sweep(plan, tmp_path / "one", one_worker)
    assert not two.failed and not one.failed
    assert len({r["worker"] for r in two.records.values()}) == 2
    assert table_without_timing(tmp_path / "two") == table_without_timing(tmp_path / "one")


def test_a_killed_worker_is_replaced_and_every_case_completes(tmp_path, two_workers):
    from flexsat.cosim.sweep.execution import run_sweep

    plan = make_plan(sweep_file(tmp_path, '[sweep.vary]\n"scenario.sources[1].amplitude" = '
                                '{ uniform = [5.0, 20.0] }', samples=6, stop_time=3.0))
    pids = two_workers.run(os.getpid)
    killed = []

    def kill_a_busy_worker(done, total, failed, left):
        if done >= 1 and not killed:
            busy = [w for w, tasks in two_workers.processing().items() if tasks]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])

    outcome = run_sweep(plan, tmp_path / "out", two_workers, progress=kill_a_busy_worker)
    assert killed
    assert sorted(outcome.records) == list(range(6)) and not outcome.failed
    two_workers.wait_for_workers(2, timeout=60)
    assert killed[0] not in two_workers.run(os.getpid).values()


def test_resume_runs_only_the_cases_an_interruption_left(tmp_path, two_workers):
    from flexsat.cosim.sweep.execution import run_sweep

    plan = make_plan(sweep_file(tmp_path, ISSUE_VARY, samples=2))

    def interrupt(done, total, failed, left):
        if done >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(plan, tmp_path / "out", two_workers, progress=interrupt)
    finished = results.load_journal(tmp_path / "out" / "cases.jsonl")
    assert 2 <= len(finished) < 6
    assert sorted(int(r["case"]) for r in results.read_table(tmp_path / "out" / "cases.csv")[1]) == \
        sorted(finished)
    with pytest.raises(ValueError, match="--resume"):
        run_sweep(plan, tmp_path / "out", two_workers)
    resumed = run_sweep(plan, tmp_path / "out", two_workers, resume=True)
    assert resumed.ran == 6 - len(finished) and sorted(resumed.records) == list(range(6))
    assert all(resumed.records[k] == finished[k] for k in finished)
    full = run_sweep(plan, tmp_path / "full", two_workers)
    assert table_without_timing(tmp_path / "out") == table_without_timing(tmp_path / "full")
    assert not full.failed


def test_a_case_whose_fmu_raises_is_recorded_failed_and_the_others_complete(tmp_path, two_workers, c_fmu):
    """The C test FMU (tests/cfmu, another tool's FMU: shipped to the workers by its content hash) returns
    fmi2Error from fmi2ExitInitializationMode for a non-positive natural_frequency."""
    from flexsat.cosim.sweep.execution import run_sweep

    fmu = c_fmu()
    (tmp_path / "filter.toml").write_text(f"""
[system]
step = 0.001
stop_time = 0.05
[fmus.amp]
fmu = "{fmu.name}"
[[scenario.sources]]
kind = "sine"
to = "amp.u"
amplitude = 1.0
frequency = 50.0
""")
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nsystem = "filter.toml"\n[sweep.vary]\n'
                    '"amp.natural_frequency" = { values = [300.0, -1.0, 600.0] }\n')
    plan = make_plan(path)
    assert list(plan.shipment) == [f"file-{hashlib.sha256(fmu.read_bytes()).hexdigest()[:16]}/{fmu.name}"]
    outcome = run_sweep(plan, tmp_path / "out", two_workers)
    rows = {int(r["case"]): r for r in results.read_table(tmp_path / "out" / "cases.csv")[1]}
    assert [rows[k]["status"] for k in range(3)] == ["ok", "failed", "ok"]
    assert "initialisation: FMU 'amp'" in rows[1]["error"] and "fmi2ExitInitializationMode" in rows[1]["error"]
    assert rows[0]["error"] == rows[2]["error"] == "" and rows[2]["duration_s"] == pytest.approx(0.05)
    assert [r["case"] for r in outcome.failed] == [1]


def test_a_drawn_value_the_parameter_set_rejects_fails_that_case_naming_it(tmp_path):
    from flexsat.cosim.sweep.execution import case_tasks, run_case

    plan = make_plan(sweep_file(tmp_path, '[sweep.vary]\n"plant.params.beams[*].youngs_modulus" = '
                                '{ values = [-1.0] }', samples=1))
    rec = run_case(case_tasks(plan, plan.cases, None)[0])
    assert rec["status"] == "failed" and "youngs_modulus" in rec["error"] and "-1.0" in rec["error"]


def test_open_loop_tip_rms_scales_with_the_impulse_amplitude_through_the_sweep(tmp_path, two_workers):
    """Without a controller the tip deflection (no sensor noise on it) is proportional to the impulse amplitude
    A up to the hub's rigid-body nonlinearity; an impulse -A gives the mirror response, so rms(A) / A is even in
    A and its deviation d(A) = (rms(A) / A) / (rms(5) / 5) - 1 grows as A^2 - 25: d(20) / d(10) = 375 / 75 = 5."""
    from flexsat.cosim.sweep.execution import run_sweep

    short_system(tmp_path, 1.0)
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nsystem = "open_loop_impulse.toml"\n[sweep.vary]\n'
                    '"scenario.sources[1].amplitude" = { values = [5.0, 10.0, 20.0] }\n')
    outcome = run_sweep(make_plan(path), tmp_path / "out", two_workers)
    rms = [outcome.records[k]["metrics"]["tip.plant.beam1.tip_deflection.rms_m"] for k in range(3)]
    d10, d20 = (rms[1] / 10) / (rms[0] / 5) - 1, (rms[2] / 20) / (rms[0] / 5) - 1
    assert rms[0] > 1e-4 and 0 < d10 < d20 < 1e-4
    assert d20 / d10 == pytest.approx(5.0, rel=0.05)


def test_worst_cases_list_failures_first_then_the_largest_metric():
    from flexsat.app.sweep_report import default_rank_metric, worst_cases

    records = {r["case"]: r for r in _records()}
    assert default_rank_metric(["control.e", "tip.rms_m"]) == "tip.rms_m"
    assert [r["case"] for r in worst_cases(records, "tip.rms_m", 3)] == [1, 2, 0]
    assert [r["case"] for r in worst_cases(records, "tip.rms_m", 2)] == [1, 2]


def test_every_case_runs_on_every_system_with_the_same_draws(tmp_path):
    path = sweep_file(tmp_path, ISSUE_VARY, samples=2)
    text = (tmp_path / "pd_rom_impulse.toml").read_text().replace('name = "pd-rom-impulse"', 'name = "pd-copy"')
    (tmp_path / "pd_copy.toml").write_text(text)
    path.write_text(path.read_text().replace('system = "pd_rom_impulse.toml"',
                                             'system = ["pd_rom_impulse.toml", "pd_copy.toml"]'))
    plan = make_plan(path)
    assert len(plan.cases) == 12 and [b.name for b in plan.systems] == ["pd-rom-impulse", "pd-copy"]
    first, second = plan.cases[:6], plan.cases[6:]
    assert [c.values for c in first] == [c.values for c in second] and {c.system for c in second} == {1}
    assert plan.documents(second[0])[0]["system"]["name"] == "pd-copy-case6"


def _wait_for(path: Path, seconds: float) -> None:
    end = time.monotonic() + seconds
    while not path.is_file():
        if time.monotonic() > end:
            raise TimeoutError(f"{path} did not appear in {seconds} s")
        time.sleep(0.2)


def test_a_real_scheduler_and_worker_pair_runs_the_sweep_command(tmp_path):
    from flexsat.app.cli import main

    scheduler_file = tmp_path / "scheduler.json"
    worker_cache = tmp_path / "worker-fmus"                 # empty: the worker gets the FMUs shipped
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = {**os.environ, "FLEXSAT_FMU_CACHE": str(worker_cache)}
    scheduler = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", "0", "--dashboard-address", ":0",
                                         "--scheduler-file", str(scheduler_file)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        _wait_for(scheduler_file, 60)
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                   str(scheduler_file), "--nthreads", "1", "--nworkers", "1",
                                   "--host", "127.0.0.1", "--no-dashboard"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        path = sweep_file(tmp_path, ISSUE_VARY, samples=1)
        code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler", str(scheduler_file),
                     "--keep-runs"])
        assert code == 0
        header, rows = results.read_table(tmp_path / "out" / "cases.csv")
        assert [r["status"] for r in rows] == ["ok"] * 3
        assert sorted(p.name for p in worker_cache.glob("*/*.fmu")) == ["pd_controller.fmu", "rom_plant.fmu"]
        assert (tmp_path / "out" / "runs" / "case-00002" / "summary.json").is_file()
        report = (tmp_path / "out" / "report.html").read_text()
        assert "data:image/png;base64," in report and "flexsat run " in report
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                os.kill(proc.pid, signal.SIGTERM)
        for proc in (worker, scheduler):
            if proc is not None:
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait()


def test_the_command_refuses_a_bad_sweep_file_before_starting_a_cluster(tmp_path, capsys):
    from flexsat.app.cli import main

    path = sweep_file(tmp_path, '[sweep.vary]\n"plant.params.hub.mas" = { values = [30.0] }')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "plant.params.hub.mas" in err and "no parameter matching" in err
    assert not (tmp_path / "out").exists()


def test_sweep_help_imports_neither_dask_nor_the_heavy_libraries():
    code = ("import sys\nfrom flexsat.app.cli import main\ntry:\n    main(['sweep', '--help'])\nexcept SystemExit:\n"
            "    pass\nprint([m for m in ('dask', 'distributed', 'matplotlib', 'fmpy', 'torch', 'scipy') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "--scheduler" in out.stdout and out.stdout.strip().splitlines()[-1] == "[]"


def test_the_command_refuses_the_folder_of_another_sweep_before_starting_a_cluster(tmp_path, capsys):
    from flexsat.app.cli import main

    path = sweep_file(tmp_path, ISSUE_VARY)
    out = tmp_path / "out"
    results.Journal(out, "another-fingerprint", {"sweep_file": "other.toml"}, resume=False)
    (out / "cases.jsonl").write_text('{"case": 0}\n')
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 2
    assert "holds another sweep (other.toml" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "pass --resume" in capsys.readouterr().err


def test_an_ssp_archive_is_a_sweep_base_with_the_cases_of_its_system_file(tmp_path):
    """[sweep] system = "pd.ssp" (the archive export-ssp writes of the system file): the same draws and the same
    metrics case by case as the sweep of the TOML file; the impulse amplitude is the source FMU's parameter there
    (docs/ssp.md) and scenario.sources[1].amplitude here."""
    from flexsat.cosim.ssp.write import export_ssp
    from flexsat.cosim.sweep.execution import case_tasks, install_fmus, run_case

    system = short_system(tmp_path, 0.3)
    system.write_text(system.read_text().replace('open_loop = "open_loop_impulse.toml"\n', ""))  # SSP has no twin
    export_ssp(system, tmp_path / "pd.ssp", embed_fmus=True)
    vary = '[sweep.vary]\n"plant.params.beams[*].youngs_modulus" = { factor = { uniform = [0.8, 1.2] } }\n'
    plans = []
    for base, amplitude in (("pd_rom_impulse.toml", "scenario.sources[1].amplitude"),
                            ("pd.ssp", "disturbance_plant_beam1_force1.source1.amplitude")):
        path = tmp_path / f"sweep-{base}.toml"
        path.write_text(f'[sweep]\nsystem = "{base}"\nsamples = 2\nseed = 4\ncase_seeds = ["plant.seed"]\n{vary}'
                        f'"{amplitude}" = {{ values = [5.0, 20.0] }}\n')
        plans.append(make_plan(path))
    toml, ssp = plans
    assert len(ssp.cases) == len(toml.cases) == 4
    install_fmus(ssp.shipment)                         # what the sweep's worker plugin does on each worker
    peaks = []
    for a, b in zip(toml.cases, ssp.cases):
        assert list(a.values.values()) == list(b.values.values()) and a.seed == b.seed
        ra, rb = (run_case(case_tasks(plan, [case], None)[0]) for plan, case in ((toml, a), (ssp, b)))
        assert ra["status"] == rb["status"] == "ok", (ra["error"], rb["error"])
        assert ra["metrics"] == rb["metrics"]
        peaks.append(rb["metrics"]["tip.plant.beam1.tip_deflection.peak_m"])
    assert peaks[2] > 3 * peaks[0]                     # the amplitude reached the source FMU: 20 N against 5 N
