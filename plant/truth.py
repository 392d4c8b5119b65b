"""The Exudyn truth plant: a steppable Block (core/block.py) with the ports of the ROM plant.

Models (`configuration`): "planar" (default), plant/truth_build.py: ANCF cable beams on a 2D rigid hub;
"3d", plant/truth_build3d.py: geometrically exact beams on a 3D rigid hub with the full inertia tensor and
3-axis attitude. Both share the readout (plant/truth_readout.py) and everything below. Time integration:
Exudyn's implicit generalized-alpha (spectral radius `spectral_radius`, default 0.9) at a fixed step
`time_step` (default 1 ms), Newton relative and absolute tolerances 1e-6 (the default 1e-8 does not converge
and the adaptive step collapses, physics.md), `automaticStepSize = False`.

Stepping: one `exu.MainSolverImplicitSecondOrder` is initialised once; each `step(t, dt, u)` writes the nodal
loads for the held inputs u (zero-order hold; point-force and distributed-load directions follow the hub attitude
at the start of the step), sets the solver's start and end time and calls `SolveSteps`.

Reaction wheels: the hub receives +tau_w and the wheel momentum, kept in body components for all three axes,
follows dh_w/dt = -tau_w, as in the ROM. Planar: only the component along the plane normal a acts (the hub is
held in the plane). 3D: the hub also feels the gyroscopic torque -omega x h_w (held over the step).

Outputs (same signals as plant/rom_plant.py, noise from its MeasurementModel):
    sensor   v = plant.truth_pzt.sensor_gain * (phi(y2) - phi(y1)), phi the hub-frame tangent angle at the nodes
             (the composite-section law, independent of the ROM's plant/pzt.py)
    q, rate  planar: rotation by theta about a, rate a dtheta/dt; 3D: the hub node's Euler parameters, body rate
    tip      hub-frame deflection of the tip node along the beam's deflection direction [m]
    modes    W_s = int rhoA psi_s w dy over the hub-frame deflection (the ROM's mass-normalised stepped-beam shapes)

State for rollback: ODE2 coordinates, velocities and accelerations, the generalized-alpha algorithmic
accelerations, the algebraic (Lagrange multiplier) coordinates, time, wheel momentum, noise generator.
"""
from __future__ import annotations

import copy

import exudyn as exu
import numpy as np

from flexsat.core import ports
from . import truth_pzt
from flexsat.core.block import Block
from flexsat.core.params import SatelliteParams
from .rom_plant import MeasurementModel
from .truth_build import PlanarModel
from .truth_build3d import DEFAULT_ELEMENTS_3D, SpatialModel
from .truth_mesh import DEFAULT_ELEMENTS

DEFAULT_TIME_STEP = 1e-3
NEWTON_TOLERANCE = 1e-6
CONFIGURATIONS = ("planar", "3d")


def build_model(params: SatelliteParams, configuration: str = "planar", elements_per_beam: int | None = None,
                clamped: bool = False):
    """The Exudyn model of a configuration; elements_per_beam None takes the configuration's default mesh."""
    if configuration == "planar":
        return PlanarModel(params, DEFAULT_ELEMENTS if elements_per_beam is None else elements_per_beam, clamped)
    if configuration == "3d":
        return SpatialModel(params, DEFAULT_ELEMENTS_3D if elements_per_beam is None else elements_per_beam, clamped)
    raise ValueError(f"configuration must be one of {CONFIGURATIONS}, got {configuration!r}")


def solver_settings(time_step: float, spectral_radius: float = 0.9) -> exu.SimulationSettings:
    """Generalized-alpha, fixed step `time_step` [s], Newton tolerances 1e-6, no output files."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    for newton in (ti.newton, s.staticSolver.newton):
        newton.relativeTolerance = NEWTON_TOLERANCE
        newton.absoluteTolerance = NEWTON_TOLERANCE
        newton.weightTolerancePerCoordinate = True    # RMS residual per coordinate: above the round-off floor
    s.staticSolver.verboseMode = 0
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    ti.automaticStepSize = False
    ti.startTime, ti.endTime, ti.numberOfSteps = 0.0, time_step, 1
    ti.generalizedAlpha.spectralRadius = spectral_radius
    ti.verboseMode = 0
    s.solution.file.write = False
    s.solution.sensors.active = False
    s.show.computationTime = False
    s.show.statistics = False
    s.show.globalTimers = False
    return s


def truth_frequencies(params: SatelliteParams, clamped: bool = False, elements_per_beam: int | None = None,
                      count: int | None = None, configuration: str = "planar") -> np.ndarray:
    """Undamped natural frequencies [Hz] of the truth model at rest, ascending.

    Free hub: the rigid-body modes (3 planar, 6 in 3D) are dropped. `count` defaults to the ROM's number of
    modes (sum of n_modes over the beams). In 3D every mode of the model counts (torsion and the stiff-plane
    bending too): see `truth_mode_shapes` to tell them apart.
    """
    return truth_mode_shapes(params, clamped, elements_per_beam, count, configuration)[0]


def truth_mode_shapes(params: SatelliteParams, clamped: bool = False, elements_per_beam: int | None = None,
                      count: int | None = None, configuration: str = "planar"):
    """(frequencies [Hz], model, ODE2 eigenvectors (n_coordinates, count)) of the truth model at rest."""
    model = build_model(params, configuration, elements_per_beam, clamped)
    count = params.n_modes if count is None else count
    rigid = 0 if clamped else model.rigid_modes
    freqs, vectors = model.mbs.ComputeODE2Eigenvalues(numberOfEigenvalues=count + rigid, convert2Frequencies=True)
    order = np.argsort(freqs)[rigid:rigid + count]
    return np.asarray(freqs)[order], model, np.asarray(vectors)[:, order]


class TruthPlant(Block):
    """The Exudyn satellite as a plant Block (inputs plant_input_ports, outputs plant_output_ports).

    Args:
        params: the satellite (the ROM's parameter set).
        elements_per_beam: mesh target (plant/truth_mesh.py); None: the configuration's default
            (planar 10, 3D 40).
        time_step: integrator step [s]; a communication step dt is split into ceil(dt / time_step) steps.
        noise: False gives exact measurements.
        seed: noise seed.
        initial_rate: initial hub rate [rad/s] (beams move rigidly with the hub): planar, a float about the
            plane normal; 3D, body components (3,).
        clamped: hub locked to ground (cantilever beams), for checks against beam theory.
        configuration: "planar" or "3d".
    """

    def __init__(self, params: SatelliteParams, elements_per_beam: int | None = None,
                 time_step: float = DEFAULT_TIME_STEP, noise: bool = True, seed: int | None = 0,
                 spectral_radius: float = 0.9, initial_rate=0.0, clamped: bool = False,
                 configuration: str = "planar"):
        self.params = params
        self.configuration = configuration
        self.model = build_model(params, configuration, elements_per_beam, clamped)
        self.time_step = time_step
        self.noise = noise
        inputs, outputs = ports.plant_input_ports(params), ports.plant_output_ports(params)
        self.input_names, self.input_units = ports.names(inputs), [p.unit for p in inputs]
        self.output_names, self.output_units = ports.names(outputs), [p.unit for p in outputs]
        self._map_inputs()
        self._sensor_gains = [np.array([truth_pzt.sensor_gain(b.params, p) for p in b.params.patches])
                              for b in self.model.beams]
        self._patch_nodes = [(np.searchsorted(b.stations, [p.start - 1e-9 for p in b.params.patches]),
                              np.searchsorted(b.stations, [p.end - 1e-9 for p in b.params.patches]))
                             for b in self.model.beams]
        self.settings = solver_settings(time_step, spectral_radius)
        self.solver = exu.MainSolverImplicitSecondOrder()
        if np.any(initial_rate):
            self.model.mbs.systemData.SetODE2Coordinates_t(self.model.initial_velocities(initial_rate),
                                                          configuration=exu.ConfigurationType.Initial)
        self.solver.InitializeSolver(self.model.mbs, self.settings)
        self._last_loads: np.ndarray | None = None   # the load vectors last written (rows of self._loads)
        self._initial = self._solver_state()
        self.reset(seed)

    # --- inputs ----------------------------------------------------------------------------------------------
    def _map_inputs(self) -> None:
        idx = {n: k for k, n in enumerate(self.input_names)}
        m, n_u = self.model, len(self.input_names)
        # Nodal moments T = torque_matrix u [N m] and transverse forces F = force_matrix u [N] of all beams (the
        # beams' torque_map and force_map on their inputs), for the loads torque loads + force loads + hub torque
        torque_rows, force_rows, self._force_beam = [], [], []
        for i, (b, beam) in enumerate(zip(self.params.beams, m.beams)):
            load = idx[f"beam{i + 1}.distributed_load"]
            for rows, columns, local in (
                    (torque_rows, [idx[ports.voltage(i + 1, j + 1)] for j in range(len(b.patches))], beam.torque_map),
                    (force_rows, [idx[f"beam{i + 1}.force{k + 1}"] for k in range(len(b.force_stations))],
                     beam.force_map)):
                block = np.zeros((local.shape[0], n_u))
                block[:, columns + [load]] = local
                rows.append(block)
            self._force_beam += [i] * beam.force_map.shape[0]
        self._torque_matrix, self._force_matrix = np.vstack(torque_rows), np.vstack(force_rows)
        self._loads = ([k for beam in m.beams for k in beam.torque_loads]
                       + [k for beam in m.beams for k in beam.force_loads] + [m.hub_torque_load])
        self._wheel_index = [idx[f"hub.wheel_torque_{a}"] for a in ports.AXES]
        self._disturbance_torque_index = [idx[f"hub.disturbance_torque_{a}"] for a in ports.AXES]

    def load_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(hub rotation R, ODE2 velocities v) at the current state: what `_set_loads` orients the loads by."""
        sd = self.model.mbs.systemData
        return self.model.hub_pose(sd.GetODE2Coordinates())[1], sd.GetODE2Coordinates_t()

    def _set_loads(self, u: np.ndarray, R: np.ndarray, v: np.ndarray) -> None:
        """Nodal loads for inputs u, force directions from the hub rotation R, gyroscopic wheel term from v."""
        m = self.model
        directions = np.array([m.force_direction(beam, R) for beam in m.beams])[self._force_beam]
        tau = u[self._wheel_index] + u[self._disturbance_torque_index]
        self._write_loads(np.vstack(((self._torque_matrix @ u)[:, None] * m.torque_axis,
                                     (self._force_matrix @ u)[:, None] * directions,
                                     m.hub_torque(tau, v, self.wheel_momentum))))

    def _write_loads(self, vectors: np.ndarray) -> None:
        """Set the vectors (rows, [N] or [N m]) of Exudyn's loads self._loads, only those that changed since the
        last call."""
        last = self._last_loads
        changed = range(len(self._loads)) if last is None else np.flatnonzero(np.any(vectors != last, axis=1))
        for k in changed:
            self.model.mbs.SetLoadParameter(self._loads[k], "loadVector", vectors[k].tolist())
        self._last_loads = vectors

    # --- Block -----------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self._restore_solver_state(self._initial)
        self.t = 0.0
        self.wheel_momentum = np.zeros(3)
        self._noise = MeasurementModel(self.params, seed)
        self._y = self._measure()

    def step(self, t: float, dt: float, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (len(self.input_names),):
            raise ValueError(f"TruthPlant.step: expected {len(self.input_names)} inputs, got shape {u.shape}")
        mbs = self.model.mbs
        self._set_loads(u, *self.load_frame())
        it = self.solver.it
        it.startTime, it.currentTime, it.endTime = t, t, t + dt
        if not self.solver.SolveSteps(mbs, self.settings):
            raise RuntimeError(f"TruthPlant: Exudyn solver failed in the step {t:.6g} s -> {t + dt:.6g} s")
        self.wheel_momentum = self.wheel_momentum - u[self._wheel_index] * dt
        self.t = t + dt
        self._y = self._measure()
        return self._y

    def outputs(self) -> np.ndarray:
        return self._y

    def static_outputs(self, u) -> np.ndarray:
        """Exact (noise-free) outputs of the static equilibrium under held inputs u (Exudyn static solver,
        geometrically nonlinear). Needs an equilibrium: use a clamped plant or self-equilibrated loads.
        The dynamic state is restored afterwards."""
        saved = self.get_state()
        self._set_loads(np.asarray(u, dtype=float), np.eye(len(self.model.beams[0].axis)),
                        np.zeros(self.model.mbs.systemData.ODE2Size()))
        settings = solver_settings(self.time_step)
        if not self.model.mbs.SolveStatic(settings):
            raise RuntimeError("TruthPlant: Exudyn static solver did not converge")
        s = self.exact_signals()
        y = np.concatenate([s["sensor"], s["quaternion"], s["rate"], s["tip"], s["modal"]])
        self.set_state(saved)
        return y

    # --- signals ---------------------------------------------------------------------------------------------
    def exact_signals(self) -> dict[str, np.ndarray]:
        """Noise-free signals at the current state: sensor, quaternion, rate, tip, modal."""
        m = self.model
        q = m.mbs.systemData.GetODE2Coordinates()
        v = m.mbs.systemData.GetODE2Coordinates_t()
        pose = m.hub_pose(q)
        sensors, tips, modal = [], [], []
        for beam, gains, (k1, k2) in zip(m.beams, self._sensor_gains, self._patch_nodes):
            phi, tip, W = m.beam_signals(beam, q, pose)
            sensors.append(gains * (phi[k2] - phi[k1]))
            tips.append(tip)
            modal.append(W)
        quaternion, rate = m.attitude(q, v)
        return {"sensor": np.concatenate(sensors), "quaternion": quaternion, "rate": rate,
                "tip": np.array(tips), "modal": np.concatenate(modal)}

    def _measure(self) -> np.ndarray:
        s = self.exact_signals()
        v, q, w = s["sensor"], s["quaternion"], s["rate"]
        if self.noise:
            v, q, w = self._noise.measure(v, q, w)
        return np.concatenate([v, q, w, s["tip"], s["modal"]])

    def angular_momentum(self):
        """Total angular momentum about the inertial origin, wheels included [N m s]: planar, the component
        along the plane normal (float); 3D, inertial components (3,)."""
        sd = self.model.mbs.systemData
        return self.model.total_angular_momentum(sd.GetODE2Coordinates(), sd.GetODE2Coordinates_t(),
                                                 self.wheel_momentum)

    # --- state -----------------------------------------------------------------------------------------------
    def _solver_state(self) -> dict:
        sd = self.model.mbs.systemData
        return {"q": np.array(sd.GetODE2Coordinates()), "v": np.array(sd.GetODE2Coordinates_t()),
                "a": np.array(sd.GetODE2Coordinates_tt()), "a_alg": np.array(self.solver.GetAAlgorithmic()),
                "ae": np.array(sd.GetAECoordinates())}

    def _restore_solver_state(self, s: dict) -> None:
        """Write a saved state back: generalized-alpha takes its algorithmic accelerations from the initial
        accelerations when it initialises without computing them; the true accelerations are set after."""
        sd, Initial, Current = self.model.mbs.systemData, exu.ConfigurationType.Initial, exu.ConfigurationType.Current
        sd.SetODE2Coordinates(s["q"], configuration=Initial)
        sd.SetODE2Coordinates_t(s["v"], configuration=Initial)
        sd.SetODE2Coordinates_tt(s["a_alg"], configuration=Initial)
        sd.SetAECoordinates(s["ae"], configuration=Initial)
        ga = self.settings.timeIntegration.generalizedAlpha
        ga.computeInitialAccelerations = False
        self.solver.InitializeSolverInitialConditions(self.model.mbs, self.settings)
        ga.computeInitialAccelerations = True
        sd.SetODE2Coordinates_tt(s["a"], configuration=Current)
        sd.SetAECoordinates(s["ae"], configuration=Current)

    def get_state(self) -> dict:
        return {"solver": self._solver_state(), "t": self.t, "wheel_momentum": self.wheel_momentum.copy(),
                "noise": copy.deepcopy(self._noise), "y": self._y.copy()}

    def set_state(self, state: dict) -> None:
        self._restore_solver_state(state["solver"])
        self.t = state["t"]
        self.wheel_momentum = state["wheel_momentum"].copy()
        self._noise = copy.deepcopy(state["noise"])
        self._y = state["y"].copy()
