"""Model-fidelity validation: does a design made on the ROM hold on the FE truth? (`flexsat validate`)

Every time response is a co-simulation run of FMUs through the master (cosim/runner.py): the ROM plant FMU and
the truth plant FMU get the same disturbance inputs, alone (open loop) and with each controller designed on the
ROM. The report (app/report.py) and metrics.json hold:

0. run: flexsat version, date, seed and the configuration;
1. frequencies: bare beams, Euler-Bernoulli clamped values against each model's own eigen-analysis; with the
   patches, ROM against truth, clamped and free-floating;
2. PZT authority: static tip per volt of each patch, the ROM's law against the truth's;
3. open loop: each of the paper's disturbances at a small and a large amplitude; ROM vs truth NRMSE and peak
   error of the tip deflection, a patch sensor and the attitude angle; the validity sweep in impulse amplitude;
4. closed loop: each controller on the ROM, the nominal truth and the perturbed truth (`truth_perturbation`, the
   model-uncertainty case; ROM and controllers stay nominal) under the paper's impulse: RMS / peak tip
   deflection, reduction against open loop, settling time, control effort, time in saturation, attitude error,
   the gap between ROM-predicted and truth performance, tip traces and truth-ROM error traces;
5. the paper's figures: mode shapes (Fig. 4), modal coefficients and PZT modal force of NMPC vs PD on the nominal
   truth (Fig. 5, 6) and of NARX vs PD on the perturbed truth (Fig. 7, 8); truth modal coefficients are the
   projection of its deflection on the ROM's mode shapes.

Checks against `Tolerances` (app/validation_config.py) are listed at the top; `passed` is their conjunction.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import shutil
from pathlib import Path

import numpy as np
import tomli_w

from flexsat.core import params as parameters
from flexsat.core.schema import ConfigError, problem
from flexsat.cosim.resolve import cache_dir, cached_fmu
from flexsat.fmus import registry
from flexsat.plant import pzt, truth_pzt
from flexsat.plant.modes import cantilever_frequencies
from flexsat.plant.rom import CoupledROM
from flexsat.plant.truth import truth_frequencies

from . import figures
from flexsat.core import metrics
from .report import Report
from .commands.common import ProgressBar
from flexsat.cosim.runner import json_safe, load_results, run_system
from .validation_config import ValidationConfig

IMPULSE_CLOSED_LOOP = 10.0  # [N], the paper's mid-range impulse for the controller comparison
# The plants every controller runs on: the ROM it was designed on, the nominal truth, and the perturbed truth
# (the model-uncertainty case, ValidationConfig.truth_perturbation).
CLOSED_LOOP_PLANTS = ("rom", "truth", "truth_perturbed")
PLANT_LABELS = {"rom": "ROM", "truth": "truth", "truth_perturbed": "perturbed truth"}
# The PD of the paper's figure pairs (Figs. 5-8), in order of preference, with its label: the PD tuned on its effort
# (docs/baselines.md) before the swept-best PD, which sits at its bounds (bang-bang) and is kept as a reference.
PD_BASELINES = {"pd_pareto": "Pareto PD", "pd": "PD"}
BOUND_FRACTION = 0.5       # a controller whose commands sit at a voltage bound this long "sits at its bounds"


def rom_params(nominal: parameters.SatelliteParams, config: ValidationConfig) -> parameters.SatelliteParams:
    """The parameter set the ROM (and every controller designed on it) is built from: the nominal one with
    `rom_stiffness_factor` and the `rom_perturbation` factors (1 by default)."""
    return config.rom_perturbation.apply(nominal.with_beam_stiffness(config.rom_stiffness_factor))


def _source(kind: str, amplitude: float, params: parameters.SatelliteParams) -> dict:
    d = params.disturbances
    target = "plant.beam1.force1"
    if kind == "impulse":
        return {"kind": "impulse", "to": target, "amplitude": amplitude, "start": 0.1,
                "duration": d.impulse_duration}
    if kind == "sine":
        return {"kind": "sine", "to": target, "amplitude": amplitude, "frequency": d.sine_frequency}
    return {"kind": "random", "to": target, "std": amplitude, "bandwidth": d.random_bandwidth}


class Validation:
    """`fresh`: rebuild every FMU (and design) instead of taking it from the FMU cache `fmu_dir`
    (cosim/resolve.py; default $FLEXSAT_FMU_CACHE or ~/.cache/flexsat/fmus)."""

    def __init__(self, config: ValidationConfig, out_dir: str | Path, stream=None, fresh: bool = False,
                 fmu_dir=None):
        self.config = config
        self.fresh, self.fmu_dir = fresh, fmu_dir
        self.reused: list[str] = []          # FMUs (with their designs) taken from the cache
        self._runs: dict[str, Path] = {}     # run folder by system (without its name), see `run`
        self.out = Path(out_dir).resolve()
        self.nominal = parameters.load(config.params) if config.params else parameters.default_params()
        _check_layout(self.nominal, config.params or "the default parameter set")
        self.rom_params = rom_params(self.nominal, config)
        self.perturbed = config.truth_perturbation.apply(self.nominal)
        self.rom = CoupledROM(self.rom_params)
        n_runs = (2 * (2 * len(config.amplitudes) + len(config.validity_amplitudes))
                  + len(CLOSED_LOOP_PLANTS) * (1 + len(config.controllers)))
        self._total, self._done = n_runs + len(CLOSED_LOOP_PLANTS) + len(config.controllers), 0
        self._bar = ProgressBar("flexsat validate", stream)
        self.report = Report("flexsat model-fidelity validation")
        self.metrics: dict = {"config": dataclasses.asdict(config)}

    def _advance(self, label: str) -> None:
        self._done += 1
        self._bar(self._done, self._total)
        if self._done == self._total:
            self._bar.close()

    # --- FMUs and runs ----------------------------------------------------------------------------------------
    def build(self) -> None:
        """The FMUs of the runs, from the FMU cache (built there when missing or `fresh`), copied with their
        design files into out/fmus/<plant or controller>/: the ROM plant and every controller from the ROM's
        parameter set (the controllers are designed on the ROM), the truth plant from the nominal one and, as
        "truth_perturbed", from the perturbed one (the model-uncertainty case)."""
        wanted = [("rom", registry.plant("rom"), self.rom_params), ("truth", registry.plant("truth"), self.nominal),
                  ("truth_perturbed", registry.plant("truth"), self.perturbed)]
        wanted += [(name, registry.controller(name), self.rom_params) for name in self.config.controllers]
        self.fmus = {}                                   # keys: plant kinds and controller names
        for key, spec, params in wanted:
            entry = cached_fmu(spec.fmu, params, self.config.seed, self.fmu_dir, fresh=self.fresh)
            folder = self.out / "fmus" / key
            folder.mkdir(parents=True, exist_ok=True)
            self.fmus[key] = Path(shutil.copy2(entry.path, folder / entry.path.name))
            if entry.design_dir is not None:
                shutil.copytree(entry.design_dir, folder / entry.design_dir.name, dirs_exist_ok=True)
            if entry.reused:
                self.reused.append(spec.fmu + ("" if key == spec.name else f" ({key})")
                                   + (" (with its design)" if spec.design else ""))
            self._advance(f"{key} FMU")

    def cache_note(self) -> str | None:
        """What was taken from the FMU cache, for the user (None: everything was built now)."""
        if not self.reused:
            return None
        return (f"reused from the FMU cache {cache_dir(self.fmu_dir)} (same sources, parameters and seed): "
                f"{', '.join(self.reused)}; --fresh rebuilds")

    def system_tables(self, name: str, plant: str, controller: str | None, source: dict, duration: float,
                      noise: bool) -> dict:
        """The system file (docs/cosim.md) of one run as TOML tables: `plant` (a key of self.fmus) alone or in
        closed loop with `controller` at its validation options, under the disturbance `source`."""
        plant_parameters = {"noise": noise, "seed": self.config.seed}
        if plant.startswith("truth"):
            plant_parameters["elements_per_beam"] = self.config.truth_elements
        system = {
            "system": {"name": name, "step": self.config.step, "stop_time": duration, "order": "gauss-seidel",
                       "sequence": (["ctrl", "plant"] if controller else ["plant"])},
            "fmus": {"plant": {"fmu": str(self.fmus[plant]), "parameters": plant_parameters}},
            "scenario": {"seed": self.config.seed, "sources": [source]},
        }
        if controller:
            system["fmus"]["ctrl"] = {"fmu": str(self.fmus[controller]),
                                      "parameters": registry.controller(controller).options_for_validation()}
            system["connections"] = [{"from": "plant", "to": "ctrl"}, {"from": "ctrl", "to": "plant"}]
        return system

    def run(self, name: str, plant: str, controller: str | None, source: dict, duration: float,
            noise: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(time, signals) of one co-simulation run into out/runs/<name>/. Runs are deterministic (seeded), so a
        run identical to an earlier one but for its name (the validity sweep repeats the open-loop impulses) is
        not repeated: its folder holds its system.toml and `results_in.txt` naming the folder with the results."""
        folder = self.out / "runs" / name
        folder.mkdir(parents=True, exist_ok=True)
        system = self.system_tables(name, plant, controller, source, duration, noise)
        path = folder / "system.toml"
        path.write_text(tomli_w.dumps(system))
        key = json.dumps({**system, "system": {**system["system"], "name": None}}, sort_keys=True)
        if key in self._runs:
            (folder / "results_in.txt").write_text(f"{self._runs[key].name}\n")
            self._advance(name)
            return load_results(self._runs[key])
        outcome = run_system(path, folder, twin=False)
        self._runs[key] = folder
        self._advance(name)
        if not outcome.ok:
            raise RuntimeError(f"run {name} failed: {outcome.result.message}")
        return load_results(folder)

    # --- sections ---------------------------------------------------------------------------------------------
    def run_information(self, configuration: dict | None = None, command: str = "flexsat validate") -> None:
        """What produced this report: flexsat version, date, seeds, the configuration and the parameter sets
        (`configuration`: the plain data of the command's own configuration, default the validation's)."""
        import flexsat
        cfg, r = self.config, self.report
        configuration = dataclasses.asdict(cfg) if configuration is None else configuration
        info = {"flexsat_version": flexsat.__version__,
                "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "seed": cfg.seed, "parameters": cfg.params or "default_params() (Table I)"}
        self.metrics["run"] = info
        r.heading("Run")
        r.table(["item", "value"], [[k, v] for k, v in info.items()]
                + [["truth perturbation", cfg.truth_perturbation.describe() or "none"],
                   ["ROM perturbation", cfg.rom_perturbation.describe() or "none"]])
        r.paragraph("Seed: the sensor noise of every run, the random disturbances and the controllers' designs "
                    f"(NARX training). The configuration of this run (TOML, `{command} --config`):")
        r.preformatted(tomli_w.dumps(_without_none(configuration)))

    def frequencies(self) -> None:
        """Bare beams (the patches' passive mass and stiffness left out, `SatelliteParams.bare`): on a fixed hub the
        beams decouple, so the clamped spectrum is the union of every beam's Euler-Bernoulli cantilever frequencies
        (n_modes of each, any number and layout of beams); each model's own eigen-analysis (the ROM's stepped-beam
        finite elements, the truth's mesh), sorted, is compared with that union, each labelled with its beam and
        mode. Patches in (the models as run): the ROM against the truth, clamped and free-floating (the kept
        modes)."""
        cfg, tol, r = self.config, self.config.tolerances, self.report
        analytic, labels = _clamped_spectrum(self.nominal)
        n = len(analytic)
        rom_bare = np.sort(CoupledROM(self.rom_params.bare()).natural_frequencies(clamped=True))
        truth_bare = np.sort(truth_frequencies(self.nominal.bare(), clamped=True,
                                               elements_per_beam=cfg.truth_elements))
        rom_c = np.sort(self.rom.natural_frequencies(clamped=True))
        truth_c = np.sort(truth_frequencies(self.nominal, clamped=True, elements_per_beam=cfg.truth_elements))
        if len(rom_bare) != n or len(truth_bare) < n or len(truth_c) < n:
            raise ValueError(f"clamped spectra: {n} Euler-Bernoulli modes ({', '.join(labels)}), "
                             f"{len(rom_bare)} ROM and {len(truth_bare)} truth frequencies")
        truth_bare, truth_c = truth_bare[:n], truth_c[:n]
        rom_f = self.rom.natural_frequencies()
        truth_f = np.asarray(truth_frequencies(self.nominal, clamped=False, elements_per_beam=cfg.truth_elements))
        n_free = min(self.nominal.n_modes, len(rom_f), len(truth_f))
        rom_f, truth_f = rom_f[:n_free], truth_f[:n_free]
        err = lambda a, b: 100 * np.abs(np.asarray(a) - b) / b  # noqa: E731
        self.metrics["frequencies"] = {
            "clamped_modes": labels,
            "analytic_clamped_hz": analytic.tolist(), "rom_bare_clamped_hz": rom_bare.tolist(),
            "truth_bare_clamped_hz": truth_bare.tolist(), "rom_clamped_hz": rom_c.tolist(),
            "truth_clamped_hz": truth_c.tolist(), "rom_free_hz": rom_f.tolist(), "truth_free_hz": truth_f.tolist(),
            "rom_clamped_error_percent": err(rom_bare, analytic).tolist(),
            "truth_clamped_error_percent": err(truth_bare, analytic).tolist(),
            "clamped_gap_percent": err(rom_c, truth_c).tolist(),
            "free_gap_percent": err(rom_f, truth_f).tolist()}
        r.check("ROM clamped frequencies vs Euler-Bernoulli, bare beams", err(rom_bare, analytic).max(),
                tol.rom_clamped_frequency_error_percent, "%")
        r.check("truth clamped frequencies vs Euler-Bernoulli, bare beams", err(truth_bare, analytic).max(),
                tol.truth_clamped_frequency_error_percent, "%")
        r.check("clamped frequencies with patches, ROM vs truth", err(rom_c, truth_c).max(),
                tol.clamped_frequency_gap_percent, "%")
        r.check("free-floating frequencies with patches, ROM vs truth", err(rom_f, truth_f).max(),
                tol.free_frequency_gap_percent, "%")
        r.heading("Natural frequencies")
        r.paragraph("Clamped: the beams on a fixed hub; free: the hub floating free (rigid-body modes dropped). "
                    "Bare beams: the patches' passive mass and stiffness left out, so that Euler-Bernoulli's closed "
                    "form applies; each model's own eigen-analysis is compared with it. With patches (the models "
                    "as run): the composite section over each patch span; ROM against truth.")
        r.table(["mode", "Euler-Bernoulli [Hz]", "ROM bare [Hz]", "truth bare [Hz]", "ROM err [%]", "truth err [%]",
                 "ROM with patches [Hz]", "truth with patches [Hz]", "gap [%]"],
                [[labels[k], analytic[k], rom_bare[k], truth_bare[k], err(rom_bare, analytic)[k],
                  err(truth_bare, analytic)[k], rom_c[k], truth_c[k], err(rom_c, truth_c)[k]] for k in range(n)])
        r.table(["mode", "ROM free [Hz]", "truth free [Hz]", "gap [%]"],
                [[k + 1, rom_f[k], truth_f[k], err(rom_f, truth_f)[k]] for k in range(n_free)])
        r.figure(figures.mode_shapes(self.rom.modes[0], 4),
                 "Fig. 4: clamped-free mode shapes of beam 1 with the patches (stepped beam), psi_s / psi_s(L) "
                 "(dimensionless) against the station along the beam [m]")

    def pzt_statics(self) -> None:
        """Static tip deflection per volt of each patch of beam 1, clamped hub: the ROM (its modes and static
        correction, i.e. its PZT law) against the truth's static solution (its own composite-section law)."""
        from flexsat.plant.truth import TruthPlant      # Exudyn only when the validation runs
        r, tol = self.report, self.config.tolerances
        truth = TruthPlant(self.nominal, elements_per_beam=self.config.truth_elements, noise=False, clamped=True)
        tip = truth.output_names.index("beam1.tip_deflection")
        rows, gaps = [], []
        for k, (i, j, _) in enumerate(self.rom_params.patches()):
            if i != 0:
                continue
            V = np.zeros(self.rom.n_pzt)
            V[k] = 1.0
            W = np.linalg.solve(self.rom.stiffness, self.rom.pzt_modal_force @ V)
            rom_tip = float(self.rom.tip_deflections(self.rom.initial_state(modal=W), V)[0])
            truth_tip = float(truth.static_outputs(truth.input_vector({f"beam1.pzt{j + 1}.voltage": 1.0}))[tip])
            gaps.append(100 * abs(rom_tip / truth_tip - 1))
            rows.append([f"beam1 pzt{j + 1}", 1e6 * rom_tip, 1e6 * truth_tip, gaps[-1]])
        self.metrics["pzt_statics"] = {"rows": rows, "gap_percent": gaps}
        r.check("PZT static tip per volt, ROM vs truth", max(gaps), tol.pzt_static_gap_percent, "%")
        r.heading("PZT authority")
        r.paragraph("Static tip deflection of beam 1 per volt on each of its patches, hub clamped: the ROM (pin-force "
                    "law, its modes with the static correction of the truncated ones) against the truth (the exact "
                    "composite section, its own static solution).")
        r.table(["patch", "ROM [um/V]", "truth [um/V]", "gap [%]"], rows)

    def open_loop(self) -> None:
        cfg, r = self.config, self.report
        r.heading("Open loop: ROM against truth")
        r.paragraph("The same disturbance on beam 1's tip force input of both plant FMUs, no controller, noise off. "
                    "NRMSE = |ROM - truth| / |truth - mean(truth)|; peak error relative to the truth's peak. "
                    "Patch strain: mean bending strain of the beam surface under patch 1 of beam 1, from its sensor "
                    "read back through each plant's own sensor law (the truth's reads 8 % less voltage per strain, "
                    "docs/truth.md); the sensor NRMSE compares the voltages themselves.")
        rows, results = [], {}
        for kind, amplitudes in cfg.amplitudes.items():
            for label, amp in zip(("small", "large"), amplitudes):
                src = _source(kind, amp, self.nominal)
                t, rom = self.run(f"open_{kind}_{label}_rom", "rom", None, src, cfg.open_loop_duration, False)
                _, truth = self.run(f"open_{kind}_{label}_truth", "truth", None, src, cfg.open_loop_duration, False)
                entry = _fidelity(rom, truth)
                results[f"{kind}_{label}"] = {"amplitude": amp, **entry}
                rows.append([kind, label, amp, entry["tip_nrmse"], entry["tip_peak_error"],
                             entry["sensor_nrmse"], entry["attitude_nrmse"]])
                both = {"ROM": rom, "truth": truth}
                tips = {k: 1e3 * v["plant.beam1.tip_deflection"] for k, v in both.items()}
                r.figure(figures.panels(t, [
                    ("tip deflection [mm]", tips),
                    ("truth - ROM tip [mm]", {"truth - ROM": tips["truth"] - tips["ROM"]}),
                    ("patch strain [1e-6]", {k: 1e6 * self._patch_strain(v, k == "truth") for k, v in both.items()}),
                    ("attitude [mrad]", {k: 1e3 * _attitude(v) for k, v in both.items()})],
                    f"{kind} {amp:g} ({label}): ROM vs truth"),
                    f"Open loop, {kind} disturbance, {label} amplitude {amp:g} N{' std' if kind == 'random' else ''}: "
                    "beam 1 tip deflection [mm], its truth - ROM error [mm], patch 1 mean surface strain [1e-6] "
                    "and attitude angle [mrad] against time [s], ROM and nominal truth")
                if label == "small":
                    r.check(f"open-loop tip NRMSE, {kind} small", entry["tip_nrmse"],
                            cfg.tolerances.open_loop_tip_nrmse_small)
        self.metrics["open_loop"] = results
        r.table(["disturbance", "amplitude", "value", "tip NRMSE", "tip peak error", "sensor NRMSE",
                 "attitude NRMSE"], rows)

    def validity(self) -> None:
        """Where the (small-deflection) ROM stops being valid: impulse amplitude sweep on both plants."""
        cfg, r = self.config, self.report
        amps = cfg.validity_amplitudes
        nrmse = []
        for amp in amps:
            src = _source("impulse", amp, self.nominal)
            _, rom = self.run(f"validity_{amp:g}_rom", "rom", None, src, cfg.open_loop_duration, False)
            _, truth = self.run(f"validity_{amp:g}_truth", "truth", None, src, cfg.open_loop_duration, False)
            nrmse.append(_fidelity(rom, truth)["tip_nrmse"])
        limit = cfg.tolerances.open_loop_tip_nrmse_small
        valid = [a for a, e in zip(amps, nrmse) if e <= limit]
        self.metrics["validity"] = {"impulse_amplitudes_n": list(amps), "tip_nrmse": nrmse,
                                    "largest_valid_impulse_n": max(valid) if valid else None}
        r.heading("Validity of the ROM")
        r.paragraph("The ROM's deflection is linear along the undeformed beam; the truth plant is geometrically "
                    f"nonlinear. Tip NRMSE of the ROM against the truth for growing impulses: the ROM holds to "
                    f"{limit:g} NRMSE up to {max(valid) if valid else 'none'} N of the amplitudes tried.")
        r.table(["impulse [N]", "tip NRMSE"], [[a, e] for a, e in zip(amps, nrmse)])
        r.figure(figures.amplitude_sweep(amps, {"tip deflection": np.array(nrmse)}, limit, "impulse amplitude [N]",
                                         "ROM validity"),
                 "Tip-deflection NRMSE, ROM vs truth (dimensionless), against the impulse amplitude [N] of a "
                 f"{self.nominal.disturbances.impulse_duration:g} s pulse")

    def closed_loop(self) -> None:
        cfg, tol, r = self.config, self.config.tolerances, self.report
        src = _source("impulse", IMPULSE_CLOSED_LOOP, self.nominal)
        runs: dict[tuple[str, str], tuple] = {}
        for plant in CLOSED_LOOP_PLANTS:
            runs[(plant, "open")] = self.run(f"closed_open_{plant}", plant, None, src, cfg.closed_loop_duration, True)
            for ctrl in cfg.controllers:
                runs[(plant, ctrl)] = self.run(f"closed_{ctrl}_{plant}", plant, ctrl, src,
                                               cfg.closed_loop_duration, True)
        lower, upper = self.rom_params.voltage_bounds()
        table, results, at_bounds = [], {}, []
        for ctrl in cfg.controllers:
            results[ctrl] = {}
            for plant in CLOSED_LOOP_PLANTS:
                t, sig = runs[(plant, ctrl)]
                _, ref = runs[(plant, "open")]
                results[ctrl][plant] = e = _performance(t, sig, ref, len(self.nominal.beams), lower, upper,
                                                        cfg.settling_fraction)
                table.append([ctrl, PLANT_LABELS[plant], e["rms_tip_m"] * 1e3, e["peak_tip_m"] * 1e3,
                              e["reduction_percent"], e["settling_time_s"], e["effort_rms_v"],
                              e["saturation_time_s"], e["attitude_rms_rad"] * 1e3])
                if e["saturation_time_s"] >= BOUND_FRACTION * t[-1]:
                    at_bounds.append(f"{ctrl} on the {PLANT_LABELS[plant]} ({e['saturation_time_s']:.2g} s of "
                                     f"{t[-1]:.2g} s)")
            rom_rms = results[ctrl]["rom"]["rms_tip_m"]
            for plant in ("truth", "truth_perturbed"):
                results[ctrl][f"{plant}_rms_gap_percent"] = 100 * abs(results[ctrl][plant]["rms_tip_m"] / rom_rms - 1)
            gap = results[ctrl]["rms_gap_percent"] = results[ctrl]["truth_rms_gap_percent"]
            r.check(f"{ctrl}: truth RMS tip vs ROM prediction", gap, tol.closed_loop_rms_gap_percent, "%")
            for plant in ("truth", "truth_perturbed"):
                r.check(f"{ctrl}: RMS tip reduction on the {PLANT_LABELS[plant]} plant",
                        results[ctrl][plant]["reduction_percent"], tol.closed_loop_min_reduction_percent, "%",
                        at_least=True)
        self.metrics["closed_loop"] = results
        r.heading("Closed loop: controllers designed on the ROM, run on the ROM, the truth and the perturbed truth")
        r.paragraph(f"{IMPULSE_CLOSED_LOOP:g} N impulse for {self.nominal.disturbances.impulse_duration:g} s at "
                    f"the tip of beam 1, sensor noise on. Perturbed truth (model uncertainty): the truth plant with "
                    f"{cfg.truth_perturbation.describe() or 'no factor'}; the ROM and every controller stay nominal. "
                    "RMS and peak tip: of the worst beam (the RMS over time of each beam's tip deflection, the "
                    f"largest of them). Settling: the time after which every tip stays within "
                    f"{100 * cfg.settling_fraction:g} % of the open-loop peak on the same plant (inf: not within the "
                    "run). Reduction: of the RMS tip against open loop on the same plant. Saturated: time with a "
                    "command at a voltage bound.")
        r.table(["controller", "plant", "RMS tip [mm]", "peak tip [mm]", "reduction [%]", "settling [s]",
                 "effort RMS [V]", "saturated [s]", "attitude RMS [mrad]"], table)
        if at_bounds:
            r.paragraph(f"At its voltage bounds (saturated at least {100 * BOUND_FRACTION:g} % of the run, bang-bang "
                        "rather than the linear law it was designed as): " + "; ".join(at_bounds) + ".")
        for ctrl in cfg.controllers:
            t, rom_sig = runs[("rom", ctrl)]
            tips = {PLANT_LABELS[p]: 1e3 * runs[(p, ctrl)][1]["plant.beam1.tip_deflection"] for p in CLOSED_LOOP_PLANTS}
            errors = {f"{PLANT_LABELS[p]} - ROM": tips[PLANT_LABELS[p]] - tips["ROM"] for p in ("truth", "truth_perturbed")}
            r.figure(figures.panels(t, [("tip deflection [mm]", tips), ("truth - ROM [mm]", errors)],
                                    f"{ctrl.upper()}: closed loop on the three plants"),
                     f"{ctrl.upper()} in closed loop, {IMPULSE_CLOSED_LOOP:g} N x "
                     f"{self.nominal.disturbances.impulse_duration:g} s impulse: beam 1 tip deflection [mm] against "
                     "time [s] on the ROM, the nominal truth and the perturbed truth; below, each truth minus the "
                     "ROM [mm]")
        self._paper_figures(runs)

    def _paper_figures(self, runs, pairs=None) -> None:
        """The paper's Figs. 5-8 from `runs` {(plant, controller): (t, signals)}: for each (controller,
        registry.PaperFigure) of `pairs` (default: the declarations' paper_figure, fmus/registry.py), its modal
        coefficients and PZT modal force against the PD baseline: the PD tuned on its effort (`pd_pareto`) when it
        runs, else the swept-best PD (`pd`, which bangs at its voltage bounds and would make "smoother than PD" nearly
        guaranteed, issue 16); no figure without either."""
        r = self.report
        if pairs is None:
            pairs = [(name, spec.paper_figure) for name, spec in registry.controllers().items() if spec.paper_figure]
        base = next((b for b in PD_BASELINES if b in self.config.controllers), None)
        for ctrl, figure in pairs:
            if ctrl not in self.config.controllers or base is None:
                continue
            plant, fig, title = figure.plant, figure.label, figure.title
            if plant not in CLOSED_LOOP_PLANTS:
                raise ValueError(f"controller {ctrl!r}: paper_figure plant {plant!r} is not a closed-loop plant of "
                                 f"the validation ({', '.join(CLOSED_LOOP_PLANTS)})")
            t, _ = runs[(plant, base)]
            sigs = {PD_BASELINES[base] if name == base else name.upper(): runs[(plant, name)][1] for name in (base, ctrl)}
            n = min(3, self.rom_params.beams[0].n_modes)
            coeff = {k: _modal_coefficients(v, n) for k, v in sigs.items()}
            force = {k: self._modal_force(v, n) for k, v in sigs.items()}
            r.figure(figures.panels(t, [(f"W{s + 1} [kg^0.5 m]", {k: v[:, s] for k, v in coeff.items()})
                                        for s in range(n)], f"{title}: modal coefficients"),
                     f"{fig}: first {n} modal coefficients W_s [kg^0.5 m] of beam 1 against time [s], {title}; PD: "
                     f"the {PD_BASELINES[base]} (`{base}`)")
            r.figure(figures.panels(t, [(f"F_c{s + 1} [N m kg^-0.5]", {k: v[:, s] for k, v in force.items()})
                                        for s in range(n)], f"{title}: PZT modal force"),
                     f"{fig}: PZT modal force F_c = sum_j M_j (psi'(y2) - psi'(y1)) [N m kg^-0.5] on beam 1's first "
                     f"modes against time [s], {title}; PD: the {PD_BASELINES[base]} (`{base}`)")

    def _patch_strain(self, sig: dict, truth: bool) -> np.ndarray:
        """Mean surface strain under beam 1's patch 1 from its sensor voltage, read back through the sensor law of
        the plant that produced it (the ROM's plant/pzt.py, the truth's plant/truth_pzt.py)."""
        beam = self.nominal.beams[0] if truth else self.rom_params.beams[0]
        patch = beam.patches[0]
        gain = (truth_pzt if truth else pzt).sensor_gain(beam, patch)
        return pzt.mean_surface_strain(beam, patch, sig["plant.beam1.pzt1.sensor"] / gain)

    def _modal_force(self, sig: dict, n_modes: int) -> np.ndarray:
        """F_c(t) for beam 1's first modes from the recorded PZT voltages (Eq. 16-17 corrected)."""
        sl = self.rom.modal_slices[0]
        cols = [k for k, (i, _, _) in enumerate(self.rom_params.patches()) if i == 0]
        V = np.column_stack([sig[f"plant.beam1.pzt{j + 1}.voltage"] for j in range(len(cols))])
        return V @ self.rom.pzt_modal_force[sl, cols].T[:, :n_modes]

    # --- the whole validation ---------------------------------------------------------------------------------
    def execute(self) -> tuple[Report, dict]:
        self.out.mkdir(parents=True, exist_ok=True)
        self.build()
        self.run_information()
        self.frequencies()
        self.pzt_statics()
        self.open_loop()
        self.validity()
        self.closed_loop()
        self.metrics["checks"] = [c.as_dict() for c in self.report.checks]
        self.metrics["passed"] = self.report.passed
        self.report.write(self.out / "report.html")
        (self.out / "metrics.json").write_text(json.dumps(json_safe(self.metrics), indent=2))
        return self.report, self.metrics


def _without_none(data: dict) -> dict:
    """A configuration's plain data without its unset (None) entries, nested tables too (TOML has no null)."""
    return {k: _without_none(v) if isinstance(v, dict) else v for k, v in data.items() if v is not None}


def _check_layout(params: parameters.SatelliteParams, source: str) -> None:
    """Any number and layout of beams is validated; the disturbances act at beam 1's first force station and the
    open-loop sensor comparison reads its first patch, so beam 1 needs both (refused before anything runs)."""
    beam = params.beams[0]
    why = "flexsat validate applies its disturbances at beam 1's first force station and compares its first patch"
    problems = [problem(f"beams[0].{key}", f"at least one {what} on beam 1 ({beam.name}): {why}", found="none")
                for key, what in (("force_stations", "force station"), ("patches", "PZT patch"))
                if not getattr(beam, key)]
    if problems:
        raise ConfigError(source, problems)


def _clamped_spectrum(params: parameters.SatelliteParams) -> tuple[np.ndarray, list[str]]:
    """Every beam's Euler-Bernoulli cantilever frequencies [Hz] (its n_modes), sorted, and their labels."""
    entries = sorted((f / (2 * np.pi), f"beam{i + 1} mode{k + 1}") for i, b in enumerate(params.beams)
                     for k, f in enumerate(cantilever_frequencies(b.n_modes, b.length, b.bending_stiffness,
                                                                  b.mass_per_length)))
    return np.array([f for f, _ in entries]), [label for _, label in entries]


def _modal_coefficients(sig: dict, n_modes: int) -> np.ndarray:
    return np.column_stack([sig[f"plant.beam1.mode{s + 1}"] for s in range(n_modes)])


def _attitude(sig: dict) -> np.ndarray:
    return metrics.attitude_angle(np.column_stack([sig[f"plant.hub.q{k}"] for k in range(4)]))


def _fidelity(rom: dict, truth: dict) -> dict:
    tip_r, tip_t = rom["plant.beam1.tip_deflection"], truth["plant.beam1.tip_deflection"]
    return {"tip_nrmse": metrics.nrmse(tip_t, tip_r),
            "tip_peak_error": abs(metrics.peak(tip_r) - metrics.peak(tip_t)) / metrics.peak(tip_t),
            "sensor_nrmse": metrics.nrmse(truth["plant.beam1.pzt1.sensor"], rom["plant.beam1.pzt1.sensor"]),
            "attitude_nrmse": metrics.nrmse(_attitude(truth), _attitude(rom))}


def _tips(sig: dict, n_beams: int) -> np.ndarray:
    """Tip deflections [m] of every beam, samples x beams."""
    return np.column_stack([sig[f"plant.beam{i + 1}.tip_deflection"] for i in range(n_beams)])


def patch_voltages(sig: dict) -> np.ndarray:
    """The PZT voltages [V] the plant received, samples x patches (its `.voltage` inputs, by name)."""
    return np.column_stack([sig[k] for k in sorted(sig) if k.startswith("plant.") and k.endswith(".voltage")])


def _performance(t, sig: dict, reference: dict, n_beams: int, lower, upper, settling_fraction: float) -> dict:
    """Closed-loop performance against the open-loop `reference` on the same plant. The tip figures are the
    headline ones of core/metrics.py (worst beam); the settling time is the last beam's to settle into
    `settling_fraction` of the open-loop peak."""
    tips, ref_tips = _tips(sig, n_beams), _tips(reference, n_beams)
    band = settling_fraction * metrics.tip_peak(ref_tips)
    commands = patch_voltages(sig)
    return {"rms_tip_m": metrics.tip_rms(tips), "rms_tip_per_beam_m": metrics.tip_rms_per_beam(tips).tolist(),
            "peak_tip_m": metrics.tip_peak(tips),
            "reduction_percent": metrics.reduction_percent(metrics.tip_rms(tips), metrics.tip_rms(ref_tips)),
            "settling_time_s": max(metrics.settling_time(t, tip, band) for tip in tips.T),
            "effort_rms_v": metrics.control_effort(t, commands),
            "saturation_time_s": metrics.saturation_time(t, commands, lower, upper),
            "attitude_rms_rad": metrics.rms(_attitude(sig))}
