"""One run end to end: check the system file, co-simulate, record, compute the metrics, write the summary.

    run_system("scenarios/pd_rom_impulse.toml", "out/impulse") -> RunOutcome

writes out/impulse/results.csv, results.mat (cosim/recorder.py) and summary.json:

    {"system": name, "result": {status, steps, time, message, failure, ...}, "metrics": {...},
     "reference": {...} (the open-loop twin's result, when there is one), "warnings": [...]}

Metrics (core/metrics.py), from the recorded signals chosen in [metrics] (defaults by port name):
tip deflection RMS / peak / settling time for every `tip` signal and the headline RMS / peak tip over them
(`tip_headline`: the worst beam, core/metrics.py), their reduction against the open-loop twin
(`metrics.open_loop`, run into out/<dir>/open_loop) or a reference run folder, control effort and saturation
time of the `commands`, RMS and peak attitude error from the quaternion `attitude`.
"""
from __future__ import annotations

import csv
import dataclasses
import fnmatch
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsat.core.params import PatchParams

from flexsat.core import metrics
from . import scenarios
from .interrupt import InterruptGuard
from .master import Master, RunResult
from .recorder import Recorder, package_versions
from .ssp.read import load_description
from .system import CheckedSystem, SystemDescriptionError, check_system


@dataclass
class RunOutcome:
    result: RunResult
    summary: dict
    out_dir: Path
    reference: "RunOutcome | None" = None
    interrupted: bool = False                 # Ctrl-C: stopped after the last recorded step

    @property
    def ok(self) -> bool:
        return self.result.ok and not self.interrupted and (self.reference is None or self.reference.ok)


def run_system(path, out_dir, fmu_dir=None, progress=None, reference_dir=None, twin: bool = True) -> RunOutcome:
    """Run system file `path` (TOML, or an SSP archive `.ssp`: cosim/ssp) into `out_dir` (see the module doc). SystemDescriptionError before anything runs
    (summary.json then holds status "invalid" and the problems); Ctrl-C stops after the current step."""
    out_dir = Path(out_dir)
    reference = None
    try:
        desc = load_description(path, out_dir / "ssp")
        checked = check_system(desc, fmu_dir)
        if twin and desc.metrics.open_loop and reference_dir is None:
            reference = run_system(desc.base_dir / desc.metrics.open_loop, out_dir / "open_loop", fmu_dir,
                                   progress, twin=False)
    except SystemDescriptionError as exc:          # this file's or its twin's: nothing of this run ran
        _write_invalid_summary(out_dir, path, exc)
        raise
    if reference is not None:
        if reference.interrupted:
            raise KeyboardInterrupt
        reference_dir = reference.out_dir
    recorder = Recorder.for_ports(out_dir, checked.record, desc.n_steps + 1, run_metadata(checked))
    with InterruptGuard() as guard:
        result = Master(checked, recorder, guard.between_steps(progress)).run()
    if guard.requested:
        result = _interrupted(result, recorder)
    recorder.close(result.to_dict())
    ref_signals = load_results(reference_dir)[1] if reference_dir else None
    summary = {"system": desc.name, "file": str(desc.path), "result": result.to_dict(),
               "metrics": run_metrics(checked, recorder, ref_signals) if recorder.rows else {},
               "reference": reference.summary["result"] if reference else (
                   {"folder": str(reference_dir)} if reference_dir else None),
               "warnings": checked.warnings}
    (out_dir / "summary.json").write_text(json.dumps(json_safe(summary), indent=2))
    return RunOutcome(result, summary, out_dir, reference, interrupted=guard.requested)


def _interrupted(result: RunResult, recorder: Recorder) -> RunResult:
    """The result of a run stopped by Ctrl-C after its last recorded step."""
    t = float(recorder.time[-1]) if recorder.rows else result.time
    return dataclasses.replace(result, status="interrupted", steps=max(recorder.rows - 1, 0), time=t, failure=None,
                               notes=result.notes + [f"interrupted at t = {t:.6g} s"])


def _write_invalid_summary(out_dir: Path, path, exc: SystemDescriptionError) -> None:
    """summary.json of a system that failed its checks: why nothing ran (if `out_dir` can be written)."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "summary.json").write_text(json.dumps({
            "system": Path(path).stem, "file": str(path),
            "result": {"status": "invalid", "steps": 0, "message": str(exc), "problems": exc.problems}}, indent=2))
    except OSError:
        pass


def run_metadata(checked: CheckedSystem) -> dict:
    desc = checked.description
    fmu_seeds = {f"{name}.{var}": value for name, spec in desc.fmus.items()
                 for var, value in spec.parameters.items() if "seed" in var.lower()}
    for name, md in checked.model_descriptions.items():
        for v in md.modelVariables:
            full = f"{name}.{v.name}"
            if "seed" in v.name.lower() and v.causality == "parameter" and full not in fmu_seeds:
                fmu_seeds[full] = v.start
    return {
        "system_name": desc.name,
        "system_file": str(desc.path),
        "system_toml": desc.text,
        "versions": package_versions(),
        "seeds": {"scenario": desc.scenario_seed, "sources": scenarios.seeds([s for _, s in checked.sources]),
                  "fmu_parameters": fmu_seeds},
        "order": desc.order, "step": desc.step, "start_time": desc.start_time, "stop_time": desc.stop_time,
        "fmus": {name: {"file": str(checked.paths[name]), "fmi_version": md.fmiVersion, "guid": md.guid,
                        "generation_tool": md.generationTool} for name, md in checked.model_descriptions.items()},
        "warnings": checked.warnings,
    }


def load_results(folder) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time, {name: signal}) from a run folder's results.csv."""
    with open(Path(folder) / "results.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return data[:, 0], {name: data[:, k] for k, name in enumerate(header) if k}


def _select(names: list[str], chosen, pattern: str) -> list[str]:
    return list(chosen) if chosen is not None else [n for n in names if fnmatch.fnmatchcase(n, pattern)]


def run_metrics(checked: CheckedSystem, recorder: Recorder, reference: dict | None = None) -> dict:
    """The metrics of a run from its recorded signals (see the module doc); signals not recorded are skipped."""
    m = checked.description.metrics
    names = recorder.names
    t = recorder.time
    out: dict = {"duration_s": float(t[-1] - t[0]) if len(t) else 0.0}
    tips = [n for n in _select(names, m.tip, "*.tip_deflection") if n in names]
    out["tip"] = {n: metrics.tip_metrics(t, recorder.signal(n), m.settling_band,
                                         reference.get(n) if reference else None) for n in tips}
    if tips:
        out["tip_headline"] = _headline(tips, np.column_stack([recorder.signal(n) for n in tips]), reference)
    commands = [n for n in _select(names, m.commands, "*.voltage") if n in names
                and checked.port(n).variable.causality == "output"]
    if commands:
        c = np.column_stack([recorder.signal(n) for n in commands])
        lower, upper = _limits(checked, commands, m.command_limits)
        out["control"] = {"signals": commands, "effort_rms": metrics.control_effort(t, c),
                          "limits": [lower.tolist(), upper.tolist()],
                          "saturation_time_s": metrics.saturation_time(t, c, lower, upper),
                          "saturation_fraction": metrics.saturation_fraction(c, lower, upper)}
    prefix = m.attitude or next((n[:-1] for n in names if n.endswith(".hub.q0")), None)
    if prefix and all(f"{prefix}{k}" in names for k in range(4)):
        angle = metrics.attitude_angle(np.column_stack([recorder.signal(f"{prefix}{k}") for k in range(4)]))
        out["attitude"] = {"quaternion": prefix, "rms_rad": metrics.rms(angle), "peak_rad": metrics.peak(angle)}
    return out


def _headline(names: list[str], tips: np.ndarray, reference: dict | None) -> dict:
    """The headline RMS and peak tip (core/metrics.py: worst beam) over the tip signals `names`, the signal
    with the largest RMS, and the reduction against the reference run's headline RMS."""
    per_beam = metrics.tip_rms_per_beam(tips)
    entry = {"rms_m": metrics.tip_rms(tips), "peak_m": metrics.tip_peak(tips),
             "worst": names[int(np.argmax(per_beam))]}
    if reference is not None and all(n in reference for n in names):
        entry["reduction_rms_percent"] = metrics.reduction_percent(
            entry["rms_m"], metrics.tip_rms(np.column_stack([reference[n] for n in names])))
    return entry


def _limits(checked: CheckedSystem, commands: list[str], configured) -> tuple[np.ndarray, np.ndarray]:
    """Command bounds: [metrics] command_limits, else each variable's min/max, else the parameter set's PZT
    voltage bounds (flexsat.core.params.PatchParams defaults)."""
    if configured is not None:
        return np.full(len(commands), float(configured[0])), np.full(len(commands), float(configured[1]))
    default = PatchParams(start=0.0, end=0.1)
    lo, hi = [], []
    for n in commands:
        v = checked.port(n).variable
        lo.append(float(v.min) if v.min is not None else default.voltage_min)
        hi.append(float(v.max) if v.max is not None else default.voltage_max)
    return np.array(lo), np.array(hi)


def json_safe(x):
    """inf and NaN as strings (JSON has neither), numpy scalars as floats."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else str(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x
