"""The paper's Section V as one command (`flexsat compare`, docs/compare.md): every controller on the nominal and
the perturbed truth under the paper's three disturbances, a robustness sweep over the uncertainty set, and the
paper's claims against what we measure.

The machinery is the validation's (app/validation.py, subclassed): the same FMUs from the FMU cache (controllers
designed on the nominal ROM, the truth plant from the nominal and from the perturbed parameter set), the same
co-simulation runs through the master, the same report and figures. The sweep is the sweeps engine's
(cosim/sweep: a sweep file over the system files of every controller, on a local Dask cluster by default).

Metrics of a run (`performance`), against the open loop on the same plant and disturbance:
    rms_tip_m, peak_tip_m      the worst beam's RMS and peak tip deflection (core/metrics.py)
    settling_time_s            the last beam's settling into settling_fraction x the open-loop peak (inf: never)
    rms_voltage_v, peak_voltage_v   over every patch and sample [V]
    saturation_fraction        samples with some patch voltage at a bound
    attitude_rms_rad           the hub's attitude angle from the target
    modal_rms                  per beam, the RMS of each modal coefficient W_s [kg^0.5 m] (the paper's Figs. 5, 7)
    modal_force_rate_rms       smoothness of beam 1's PZT modal force F_c = sum_j M_j (psi'(y2) - psi'(y1))
                               (Figs. 6, 8): RMS over time of dF_c/dt per mode [N m kg^-0.5 / s], lower = smoother
    and reduction_percent, effort_rms_v, saturation_time_s of the validation.
"""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import tomli_w

from flexsat.core import metrics
from flexsat.cosim.runner import json_safe, load_results
from flexsat.fmus import registry

from . import figures
from .compare_config import CompareConfig
from .report import Report
from .validation import PLANT_LABELS, Validation, _attitude, _performance, _source, _tips, patch_voltages

PLANTS = ("truth", "truth_perturbed")
OPEN = "open"
# Factors of the uncertainty set and the FMU parameters they scale (fmus/parameters.py names).
SWEEP_KEYS = {"youngs_modulus": "plant.params.beams[*].youngs_modulus", "density": "plant.params.beams[*].density",
              "hub_inertia": "plant.params.hub.inertia[*,*]", "d31": "plant.params.beams[*].patches[*].d31",
              "damping": "plant.params.beams[*].damping_ratio"}
# Metrics where larger is better (the others: smaller is better), for the sweep's worst case.
LARGER_IS_BETTER = ("reduction_percent",)


class Comparison(Validation):
    """`flexsat compare` into `out_dir` (module docstring); `execute()` -> (report, metrics)."""

    def __init__(self, config: CompareConfig, out_dir, stream=None, fresh: bool = False, fmu_dir=None):
        super().__init__(config.validation_config(), out_dir, stream, fresh, fmu_dir)
        self.compare = config
        self.report = Report("flexsat controller comparison: the paper's Section V")
        n = len(config.controllers)
        self._total = 3 + n + len(config.disturbances) * len(PLANTS) * (1 + n)
        self.metrics = {"config": dataclasses.asdict(config)}
        self.lower, self.upper = self.rom_params.voltage_bounds()
        self.n_modes = min(3, self.rom_params.beams[0].n_modes)

    # --- metrics ----------------------------------------------------------------------------------------------
    def performance(self, t, sig: dict, reference: dict) -> dict:
        """The metrics of one run against the open loop `reference` (module docstring)."""
        e = _performance(t, sig, reference, len(self.nominal.beams), self.lower, self.upper,
                         self.compare.settling_fraction)
        voltages = patch_voltages(sig)
        force = self._modal_force(sig, self.n_modes)
        e.update(rms_voltage_v=metrics.rms(voltages), peak_voltage_v=metrics.peak(voltages),
                 saturation_fraction=metrics.saturation_fraction(voltages, self.lower, self.upper),
                 modal_rms=self.modal_rms(sig),
                 modal_force_rate_rms=[metrics.rms(np.diff(force[:, s]) / np.diff(t)) for s in range(self.n_modes)])
        return e

    def open_loop_metrics(self, sig: dict) -> dict:
        """The open loop's tip, attitude and modal figures (it has no commands)."""
        tips = _tips(sig, len(self.nominal.beams))
        return {"rms_tip_m": metrics.tip_rms(tips), "peak_tip_m": metrics.tip_peak(tips),
                "attitude_rms_rad": metrics.rms(_attitude(sig)), "modal_rms": self.modal_rms(sig)}

    def modal_rms(self, sig: dict) -> dict:
        """Per beam, the RMS over time of each modal coefficient [kg^0.5 m]."""
        return {f"beam{i + 1}": [metrics.rms(sig[f"plant.beam{i + 1}.mode{s + 1}"]) for s in range(b.n_modes)]
                for i, b in enumerate(self.nominal.beams)}

    # --- sections ---------------------------------------------------------------------------------------------
    def closed_loops(self) -> None:
        """Every controller and the open loop on both truths under each disturbance."""
        cfg, r = self.compare, self.report
        self.runs, results, open_loop = {}, {}, {}
        for kind, amplitude in cfg.disturbances.items():
            src = _source(kind, amplitude, self.nominal)
            results[kind], open_loop[kind] = {}, {}
            for plant in PLANTS:
                t, ref = self.runs[(kind, plant, OPEN)] = self.run(f"{kind}_{OPEN}_{plant}", plant, None, src,
                                                                   cfg.duration, True)
                open_loop[kind][plant] = self.open_loop_metrics(ref)
                for ctrl in cfg.controllers:
                    t, sig = self.runs[(kind, plant, ctrl)] = self.run(f"{kind}_{ctrl}_{plant}", plant, ctrl, src,
                                                                       cfg.duration, True)
                    results[kind].setdefault(ctrl, {})[plant] = self.performance(t, sig, ref)
        self.metrics["closed_loop"], self.metrics["open_loop"] = results, open_loop
        r.heading("Closed loop on the nominal and the perturbed truth")
        r.paragraph(f"Every controller designed on the nominal ROM, run for {cfg.duration:g} s on the nominal truth "
                    f"and on the perturbed truth ({self.config.truth_perturbation.describe() or 'no factor'}; the "
                    "model-uncertainty case), sensor noise on, disturbances at beam 1's tip. RMS and peak tip: of the "
                    "worst beam. Settling: the time after which every tip stays within "
                    f"{100 * cfg.settling_fraction:g} % of the open-loop peak (inf: not within the run; continuous "
                    "disturbances never settle). Saturation: the fraction of samples with a patch voltage at a "
                    "bound. Smoothness of the PZT modal force: the RMS of its time derivative (lower is smoother).")
        for kind, amplitude in cfg.disturbances.items():
            r.heading(f"{kind} ({_amplitude_text(kind, amplitude, self.nominal)})", level=3)
            rows, modal_rows = [], []
            for plant in PLANTS:
                o = open_loop[kind][plant]
                rows.append([OPEN, PLANT_LABELS[plant], o["rms_tip_m"] * 1e3, o["peak_tip_m"] * 1e3, "", "", 0.0,
                             0.0, 0.0, o["attitude_rms_rad"] * 1e3])
                for ctrl in cfg.controllers:
                    e = results[kind][ctrl][plant]
                    rows.append([ctrl, PLANT_LABELS[plant], e["rms_tip_m"] * 1e3, e["peak_tip_m"] * 1e3,
                                 e["reduction_percent"], e["settling_time_s"], e["rms_voltage_v"],
                                 e["peak_voltage_v"], 100 * e["saturation_fraction"], e["attitude_rms_rad"] * 1e3])
                for ctrl, e in [(OPEN, o)] + [(c, results[kind][c][plant]) for c in cfg.controllers]:
                    modal_rows.append([ctrl, PLANT_LABELS[plant], *[1e3 * v for v in e["modal_rms"]["beam1"]],
                                       *(e["modal_force_rate_rms"] if ctrl != OPEN else [""] * self.n_modes)])
            r.table(["controller", "plant", "RMS tip [mm]", "peak tip [mm]", "reduction [%]", "settling [s]",
                     "RMS voltage [V]", "peak voltage [V]", "saturated [% of samples]", "attitude RMS [mrad]"], rows)
            n_beam1 = self.nominal.beams[0].n_modes
            r.table(["controller", "plant", *[f"W{s + 1} RMS [1e-3 kg^0.5 m]" for s in range(n_beam1)],
                     *[f"dF_c{s + 1}/dt RMS [N m kg^-0.5/s]" for s in range(self.n_modes)]], modal_rows)
            panels = [(f"{PLANT_LABELS[p]}: tip [mm]",
                       {c: 1e3 * self.runs[(kind, p, c)][1]["plant.beam1.tip_deflection"] for c in
                        (OPEN, *cfg.controllers)}) for p in PLANTS]
            t = self.runs[(kind, PLANTS[0], OPEN)][0]
            r.figure(figures.panels(t, panels, f"{kind}: every controller on both truths"),
                     f"{kind} disturbance ({_amplitude_text(kind, amplitude, self.nominal)}): beam 1 tip deflection "
                     "[mm] against time [s] of the open loop and every controller, nominal truth (top) and perturbed "
                     "truth (bottom)")
        kind = "impulse" if "impulse" in cfg.disturbances else next(iter(cfg.disturbances))
        runs = {(p, c): self.runs[(kind, p, c)] for p in PLANTS for c in cfg.controllers}
        self._paper_figures(runs, [     # the declared figure pairs (fmus/registry.py), all on the perturbed truth
            (name, dataclasses.replace(spec.paper_figure, plant="truth_perturbed", title=(
                f"{spec.paper_figure.title.split(',')[0]}, perturbed truth (model uncertainty), {kind}")))
            for name, spec in registry.controllers().items() if spec.paper_figure])

    def uncertainty_set(self) -> dict:
        """The sweep's vary table: each factor of the perturbation that is not 1, uniform between 1 and it."""
        f = self.config.truth_perturbation
        return {key: {"factor": {"uniform": sorted([getattr(f, name), 1.0])}}
                for name, key in SWEEP_KEYS.items() if getattr(f, name) != 1.0}

    def robustness_sweep(self) -> None:
        """Every controller and the open loop on the nominal truth FMU with the factors of the uncertainty set
        drawn (Latin hypercube, the same draws for every controller), through cosim/sweep on Dask."""
        from flexsat.cosim.sweep.execution import connect, run_sweep
        from flexsat.cosim.sweep.plan import make_plan

        from .sweep_report import write_report

        cfg, sw, r = self.compare, self.compare.sweep, self.report
        r.heading("Robustness sweep over the uncertainty set")
        vary = self.uncertainty_set()
        if not vary:
            r.paragraph("No sweep: the truth perturbation has no factor, so the uncertainty set is the nominal point.")
            self.metrics["sweep"] = None
            return
        folder = self.out / "sweep"
        shutil.rmtree(folder, ignore_errors=True)        # this command's own output of an earlier run
        (folder / "systems").mkdir(parents=True)
        src = _source(sw.disturbance, cfg.disturbances[sw.disturbance], self.nominal)
        files = []
        for name in (OPEN, *cfg.controllers):
            path = folder / "systems" / f"{name}.toml"
            path.write_text(tomli_w.dumps(self.system_tables(f"sweep_{name}", "truth", None if name == OPEN else name,
                                                             src, cfg.sweep_duration, True)))
            files.append(str(path))
        sweep_file = folder / "robustness.toml"
        sweep_file.write_text(tomli_w.dumps({"sweep": {"system": files, "samples": sw.samples, "seed": cfg.seed,
                                                       "method": "latin-hypercube", "vary": vary}}))
        plan = make_plan(sweep_file)
        with connect(sw.scheduler, sw.workers) as client:
            outcome = run_sweep(plan, folder, client, keep_runs=True)
        write_report(plan, outcome.records, folder)
        self.metrics["sweep"] = summary = self._sweep_summary(outcome.records, folder)
        drawn = ", ".join(f"{key} x U{entry['factor']['uniform']}" for key, entry in vary.items())
        amplitude = _amplitude_text(sw.disturbance, cfg.disturbances[sw.disturbance], self.nominal)
        r.paragraph(f"{sw.samples} Latin-hypercube samples of {drawn} "
                    f"(between the nominal truth and the perturbed one), the same draws for every controller; "
                    f"{sw.disturbance} ({amplitude}), "
                    f"{cfg.sweep_duration:g} s on the truth plant, sensor noise on. Mean and worst case over the "
                    f"samples (worst: the largest, the smallest for a reduction). The sweep's own report: "
                    f"sweep/report.html; its cases: sweep/cases.csv.")
        rows = []
        for ctrl in cfg.controllers:
            s = summary["controllers"][ctrl]
            rows.append([ctrl, s["cases"], *[v * 1e3 for k in ("rms_tip_m", "peak_tip_m") for v in
                                              (s["mean"][k], s["worst"][k])],
                         s["mean"]["reduction_percent"], s["worst"]["reduction_percent"], s["mean"]["rms_voltage_v"],
                         100 * s["worst"]["saturation_fraction"], s["worst"]["settling_time_s"],
                         1e3 * s["worst"]["attitude_rms_rad"]])
        r.table(["controller", "cases", "RMS tip mean [mm]", "RMS tip worst [mm]", "peak tip mean [mm]",
                 "peak tip worst [mm]", "reduction mean [%]", "reduction worst [%]", "RMS voltage mean [V]",
                 "saturated worst [%]", "settling worst [s]", "attitude RMS worst [mrad]"], rows)
        if summary["failed"]:
            r.paragraph(f"Failed cases ({len(summary['failed'])}): " + "; ".join(summary["failed"]))

    def _sweep_summary(self, records: dict, folder: Path) -> dict:
        """Per controller the metrics of every case against the open loop of the same sample, their mean and
        worst case (LARGER_IS_BETTER decides the direction)."""
        ok = {rec["case"]: rec for rec in records.values() if rec["status"] == "ok"}
        failed = [f"case {rec['case']} ({rec['system']}): {rec['error']}" for rec in records.values()
                  if rec["status"] != "ok"]
        open_runs = {rec["sample"]: load_results(folder / "runs" / f"case-{cid:05d}")
                     for cid, rec in ok.items() if rec["system"] == f"sweep_{OPEN}"}
        summary = {"samples": self.compare.sweep.samples, "vary": self.uncertainty_set(), "failed": failed,
                   "controllers": {}}
        for ctrl in self.compare.controllers:
            cases = []
            for cid, rec in sorted(ok.items()):
                if rec["system"] == f"sweep_{ctrl}" and rec["sample"] in open_runs:
                    t, sig = load_results(folder / "runs" / f"case-{cid:05d}")
                    cases.append({"case": cid, "values": rec["values"],
                                  **self.performance(t, sig, open_runs[rec["sample"]][1])})
            summary["controllers"][ctrl] = {"cases": len(cases), "mean": _aggregate(cases, np.mean),
                                            "worst": _aggregate(cases, None), "per_case": cases}
        return summary

    def claims(self) -> None:
        """The paper's claims (Section V, Figs. 5-8, conclusion), each with what we measure; never weakened."""
        rows = self.metrics["claims"] = paper_claims(self.metrics, self.compare.controllers)
        r = self.report
        r.heading("The paper's claims against our measurements")
        r.paragraph("Each claim as the paper states it, tested as a strict comparison on our runs: 'holds' only if "
                    "it holds on the number named; 'PD' is the swept-best PD (`pd`, bang-bang at its bounds), "
                    "'Pareto PD' the PD tuned on its effort (`pd_pareto`, at most 10 % of samples at a bound), "
                    "both are the paper's 'PD' in a different reading.")
        r.table(["claim (paper)", "disturbance", "plant", "measured", "verdict"],
                [[c["claim"], c["disturbance"], c["plant"], c["measured"], c["verdict"]] for c in rows])

    # --- the whole comparison ---------------------------------------------------------------------------------
    def execute(self) -> tuple[Report, dict]:
        self.out.mkdir(parents=True, exist_ok=True)
        self.build()
        self.run_information(dataclasses.asdict(self.compare), "flexsat compare")
        self.closed_loops()
        self.robustness_sweep()
        self.claims()
        self.report.write(self.out / "report.html")
        (self.out / "metrics.json").write_text(json.dumps(json_safe(self.metrics), indent=2))
        return self.report, self.metrics


def _amplitude_text(kind: str, amplitude: float, params) -> str:
    d = params.disturbances
    if kind == "impulse":
        return f"{amplitude:g} N for {d.impulse_duration:g} s"
    if kind == "sine":
        return f"{amplitude:g} N at {d.sine_frequency:g} Hz"
    return f"{amplitude:g} N std, {d.random_bandwidth:g} Hz band"


def _aggregate(cases: list[dict], reduce) -> dict:
    """Mean (reduce = np.mean) or worst case (reduce = None) of each number of the cases' metrics; lists and
    nested tables element by element."""
    if not cases:
        return {}

    def combine(key: str, values):
        if isinstance(values[0], dict):
            return {k: combine(key, [v[k] for v in values]) for k in values[0]}
        if isinstance(values[0], list):
            return [combine(key, list(column)) for column in zip(*values)]
        x = np.array(values, dtype=float)
        if reduce is not None:
            return float(reduce(x))
        return float(np.min(x) if key in LARGER_IS_BETTER else np.max(x))

    keys = [k for k in cases[0] if k not in ("case", "values")]
    return {k: combine(k, [c[k] for c in cases]) for k in keys}


# --- the paper's claims -------------------------------------------------------------------------------------------
NAMES = {"pd": "PD", "pd_pareto": "Pareto PD", "nmpc": "NMPC", "narx": "NARX-NND", "ppf": "PPF", "lqg": "LQG",
         "adaptive_nmpc": "adaptive NMPC"}


def _verdict(better: float, worse: float) -> str:
    if not (math.isfinite(better) or math.isfinite(worse)):
        return "not measurable (neither settles)"
    return "holds" if better < worse else "does not hold"


def paper_claims(m: dict, controllers: list[str]) -> list[dict]:
    """Rows {claim, disturbance, plant, measured, verdict} from the metrics of a comparison (see `claims`)."""
    rows = []
    loops = m.get("closed_loop", {})
    have = set(controllers)

    def add(claim, kind, plant, measured, verdict):
        rows.append({"claim": claim, "disturbance": kind, "plant": PLANT_LABELS.get(plant, plant),
                     "measured": measured, "verdict": verdict})

    config = m.get("config", {})
    # A settling time in the last two samples of a run is no settling: the tip was outside its band to the end.
    end = config.get("duration", math.inf) - 2 * config.get("step", 0.0)

    def settled(value):
        return value if value < end else math.inf

    def compare_scalar(claim, a, b, key, unit, scale, plants=PLANTS):
        for kind, loop in loops.items():
            for plant in plants:
                x, y = loop[a][plant][key], loop[b][plant][key]
                if key == "settling_time_s":
                    x, y = settled(x), settled(y)
                add(claim, kind, plant, f"{NAMES[a]} {x * scale:.4g} {unit} vs {NAMES[b]} {y * scale:.4g} {unit}",
                    _verdict(x, y))

    def compare_modes(claim, a, b, key, unit, scale, plant):
        for kind, loop in loops.items():
            x, y = loop[a][plant][key], loop[b][plant][key]
            if key == "modal_rms":
                x, y = x["beam1"][:3], y["beam1"][:3]
            better = [xi < yi for xi, yi in zip(x, y)]
            text = "; ".join(f"mode {s + 1}: {NAMES[a]} {xi * scale:.3g} vs {NAMES[b]} {yi * scale:.3g}"
                             for s, (xi, yi) in enumerate(zip(x, y)))
            add(claim, kind, plant, f"{text} {unit}", "holds" if all(better) else
                f"does not hold (better in {sum(better)} of {len(better)} modes)")

    for base in ("pd", "pd_pareto"):
        if base not in have:
            continue
        for ctrl in ("nmpc", "narx"):
            if ctrl in have:
                compare_scalar(f"{NAMES[ctrl]} suppresses vibration better than {NAMES[base]} (Sec. V; RMS tip)",
                               ctrl, base, "rms_tip_m", "mm", 1e3)
                compare_scalar(f"{NAMES[ctrl]} responds faster than {NAMES[base]} (Sec. V; settling time)",
                               ctrl, base, "settling_time_s", "s", 1.0)
        for ctrl, plant, figs in (("nmpc", "truth", ("Fig. 5", "Fig. 6")),
                                  ("nmpc", "truth_perturbed", ("Fig. 5", "Fig. 6")),
                                  ("narx", "truth_perturbed", ("Fig. 7", "Fig. 8"))):
            if ctrl in have:
                compare_modes(f"{figs[0]}: {NAMES[ctrl]}'s modal coefficients smaller than {NAMES[base]}'s in every "
                              "mode (RMS of W1-W3, beam 1)", ctrl, base, "modal_rms", "1e-3 kg^0.5 m", 1e3, plant)
                compare_modes(f"{figs[1]}: {NAMES[ctrl]}'s PZT modal force smoother than {NAMES[base]}'s (RMS of "
                              "dF_c/dt, every mode)", ctrl, base, "modal_force_rate_rms", "N m kg^-0.5/s", 1.0, plant)
    if {"nmpc", "adaptive_nmpc"} <= have:
        compare_scalar("An adaptation that earns its name: the adaptive NMPC damps the perturbed plant better than its "
                       "frozen self, the NMPC (ours, issue 16; RMS tip)", "adaptive_nmpc", "nmpc", "rms_tip_m", "mm",
                       1e3, plants=("truth_perturbed",))
    if {"nmpc", "narx"} <= have:
        compare_scalar("NARX-NND more effective than NMPC under model uncertainty (Sec. V; RMS tip)", "narx", "nmpc",
                       "rms_tip_m", "mm", 1e3, plants=("truth_perturbed",))
        sweep = m.get("sweep") or {}
        ctrls = sweep.get("controllers", {})
        if ctrls.get("narx", {}).get("cases") and ctrls.get("nmpc", {}).get("cases"):
            for stat in ("mean", "worst"):
                x, y = ctrls["narx"][stat]["rms_tip_m"], ctrls["nmpc"][stat]["rms_tip_m"]
                add(f"NARX-NND robust to parameter variations, better than NMPC (conclusion; sweep {stat} RMS tip)",
                    "sweep", "uncertainty set", f"NARX-NND {x * 1e3:.4g} mm vs NMPC {y * 1e3:.4g} mm", _verdict(x, y))
    return rows
