"""The satellite parameter set: one source of truth for the ROM, the truth plant, the FMUs and the reports.

Defaults are the paper's Table I; every value the paper leaves open is an assumption documented here and in
docs/model.md (section "Assumptions"). All quantities are SI: m, kg, s, N, V, Pa, F/m, rad.

A parameter set is loaded from / saved to TOML (`load`, `save`), validated on construction, and rejected with a
`ParameterError` that names the offending field (e.g. ``beams[0].patches[1].thickness``).
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import numpy as np
import tomli_w


class ParameterError(ValueError):
    """A parameter set is malformed; the message names the field."""


# Table I: "moments of inertia of satellite" [kg m^2]. Not a physical rigid body (see `consistent_inertia`).
PAPER_INERTIA = ((1.2, -0.05, -0.03), (-0.05, 3.02, -0.02), (-0.03, -0.02, 8.02))
# A physically consistent alternative: Table I with J_zz lowered to 4.0 so that the principal moments satisfy
# the triangle inequality; J_xx (the axis the beams' bending couples with) is unchanged.
CONSISTENT_INERTIA = ((1.2, -0.05, -0.03), (-0.05, 3.02, -0.02), (-0.03, -0.02, 4.0))


@dataclass
class PatchParams:
    """One PZT patch bonded on the +deflection face of a beam, used as actuator and collocated sensor.

    Table I gives 0.1 m x 0.1 m x 0.5 mm patches at "(0.1, 0.1), (0.5, 0.1), (0.9, 0.1)"; read as patches whose
    spans along the beam start at 0.1, 0.5 and 0.9 m (see docs/model.md).
    """
    start: float                      # y1, span start along the beam [m]
    end: float                        # y2, span end along the beam [m]
    width: float = 0.1                # b_p [m]
    thickness: float = 0.5e-3         # t_p [m]
    youngs_modulus: float = 6.9e10    # E_p [Pa] (Table I uses the beam's modulus)
    d31: float = -1.75e-10            # [m/V] (Table I prints V^-1: a unit error)
    permittivity: float = 1.5e-8      # eps33^T [F/m], PZT-5A (~1700 eps0); not in the paper
    voltage_min: float = -100.0       # [V], assumption: below the depolarisation field of a 0.5 mm patch
    voltage_max: float = 100.0        # [V]
    density: float = 7750.0           # rho_p [kg/m^3], PZT-5A class; not in the paper (assumption)
    structural: bool = True           # the patch's own mass and bending stiffness are part of the beam
                                      # (composite section over its span); False: the bare-beam model
                                      # (`SatelliteParams.bare`, `flexsat modes --bare`)

    @property
    def length(self) -> float:
        return self.end - self.start

    @property
    def capacitance(self) -> float:
        """C_p = eps33 b_p l_p / t_p [F]."""
        return self.permittivity * self.width * self.length / self.thickness


@dataclass
class BeamParams:
    """One flexible appendage, clamped to the hub at `root`, along `axis`, bending along `deflection`.

    Vectors are in the hub (body) frame. The bending plane is spanned by `axis` and `deflection`.
    """
    name: str
    root: list[float]                 # clamp point on the hub [m]
    axis: list[float]                 # unit vector along the undeformed beam
    deflection: list[float]           # unit vector of transverse deflection (perpendicular to axis)
    length: float = 1.0               # b_io [m]
    width: float = 0.3                # a_io [m]
    thickness: float = 2.0e-3         # h_io [m]
    youngs_modulus: float = 6.9e10    # E [Pa]
    density: float = 2700.0           # rho [kg/m^3]
    poisson: float = 0.33             # nu
    rigidity_model: str = "beam"      # "beam": EI = E w h^3/12; "plate": D w = E w h^3/(12 (1 - nu^2))
    n_modes: int = 3                  # cantilever modes kept in the ROM
    damping_ratio: float = 0.005      # damping ratio zeta of the first mode (assumption: 0.5 %, bare aluminium)
    damping_model: str = "stiffness"  # "stiffness": zeta_s = zeta omega_s / omega_1 (Kelvin-Voigt bending damping,
                                      # what the truth plant's ANCF element has); "modal": zeta_s = zeta
    force_stations: list[float] = field(default_factory=lambda: [1.0])  # where point forces act [m]
    load_profile: list[float] = field(default_factory=lambda: [1.0])   # distributed load p(y, t) = p(t) s(y),
                                      # s(y) = sum_k c_k (y/L)^k (dimensionless; [1.0]: uniform); p(t) is the
                                      # port beam{i}.distributed_load [N/m]
    patches: list[PatchParams] = field(default_factory=list)

    def load_shape(self, y) -> np.ndarray:
        """s(y) of the distributed load p(y, t) = p(t) s(y): the polynomial `load_profile` in y / L."""
        return np.polynomial.polynomial.polyval(np.asarray(y, dtype=float) / self.length, self.load_profile)

    @property
    def second_moment(self) -> float:
        """I = w h^3 / 12 [m^4]."""
        return self.width * self.thickness**3 / 12.0

    @property
    def bending_stiffness(self) -> float:
        """EI or D w [N m^2], by `rigidity_model`."""
        ei = self.youngs_modulus * self.second_moment
        return ei / (1.0 - self.poisson**2) if self.rigidity_model == "plate" else ei

    @property
    def mass_per_length(self) -> float:
        """rho A [kg/m]."""
        return self.density * self.width * self.thickness

    @property
    def mass(self) -> float:
        return self.mass_per_length * self.length


@dataclass
class HubParams:
    """Rigid central body; its centre of mass is the origin of the body frame."""
    inertia: list[list[float]] = field(default_factory=lambda: [list(r) for r in PAPER_INERTIA])  # [kg m^2]
    mass: float = 30.0                # [kg], assumption (not in the paper)
    radius: float = 0.25              # distance centre -> beam roots [m], assumption


@dataclass
class WheelParams:
    """Reaction wheels, modelled as a torque source on the hub with a stored momentum."""
    torque_max: float = 0.2           # per axis [N m], assumption (small-satellite wheel class)


@dataclass
class SensorParams:
    pzt_noise_std: float = 0.05       # [V], paper section V.A
    attitude_noise_std: float = 1e-4  # [rad], star-tracker class, assumption
    rate_noise_std: float = 1e-4      # [rad/s], gyro class, assumption


@dataclass
class DisturbanceParams:
    """Defaults for the paper's disturbance scenarios (section V.A) where it leaves values open."""
    impulse_duration: float = 0.01    # [s]: a 5-20 N force must be a short pulse (see docs/model.md)
    random_std: float = 0.1           # [N], white noise std
    random_bandwidth: float = 5.0     # [Hz]
    sine_frequency: float = 1.0       # [Hz], paper range 0.5-2
    sine_amplitude: float = 0.5       # [N], paper range 0.2-1


@dataclass
class SatelliteParams:
    hub: HubParams = field(default_factory=HubParams)
    beams: list[BeamParams] = field(default_factory=list)
    wheels: WheelParams = field(default_factory=WheelParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    disturbances: DisturbanceParams = field(default_factory=DisturbanceParams)

    def __post_init__(self):
        validate(self)

    # --- derived views -------------------------------------------------------------------------------------
    @property
    def n_patches(self) -> int:
        return sum(len(b.patches) for b in self.beams)

    @property
    def n_modes(self) -> int:
        return sum(b.n_modes for b in self.beams)

    def patches(self):
        """(beam index, patch index, PatchParams) for every patch, in port order."""
        return [(i, j, p) for i, b in enumerate(self.beams) for j, p in enumerate(b.patches)]

    def voltage_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        ps = [p for _, _, p in self.patches()]
        return np.array([p.voltage_min for p in ps]), np.array([p.voltage_max for p in ps])

    def replace(self, **changes) -> "SatelliteParams":
        return dataclasses.replace(self, **changes)

    def with_beam_stiffness(self, factor: float) -> "SatelliteParams":
        """The same satellite with every beam's Young's modulus E x factor (EI x factor, frequencies x sqrt):
        a deliberately wrong ROM or a stiffness-uncertain plant."""
        if factor == 1.0:
            return self
        return self.replace(beams=[dataclasses.replace(b, youngs_modulus=b.youngs_modulus * factor)
                                   for b in self.beams])

    def bare(self) -> "SatelliteParams":
        """The same satellite with the patches' passive mass and stiffness left out of the beams (they still
        actuate and sense): the uniform beams Euler-Bernoulli theory describes exactly."""
        return self.replace(beams=[dataclasses.replace(b, patches=[dataclasses.replace(p, structural=False)
                                                                   for p in b.patches]) for b in self.beams])

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def paper_patches() -> list[PatchParams]:
    """Table I's three 0.1 m patches, spans starting at 0.1, 0.5 and 0.9 m."""
    return [PatchParams(start=s, end=s + 0.1) for s in (0.1, 0.5, 0.9)]


def default_params(inertia: str = "paper", n_modes: int = 3, radius: float = 0.25) -> SatelliteParams:
    """Table I satellite: two beams along +-y of the body frame, bending along z (couple with rotation about x).

    Args:
        inertia: "paper" (Table I, not a physical rigid body) or "consistent" (J_zz = 4.0).
    """
    tensors = {"paper": PAPER_INERTIA, "consistent": CONSISTENT_INERTIA}
    if inertia not in tensors:
        raise ParameterError(f"inertia: unknown preset {inertia!r}, use one of {sorted(tensors)}")
    beams = [BeamParams(name=f"beam{k + 1}", root=[0.0, sgn * radius, 0.0], axis=[0.0, sgn, 0.0],
                        deflection=[0.0, 0.0, 1.0], n_modes=n_modes, patches=paper_patches())
             for k, sgn in enumerate((1.0, -1.0))]
    hub = HubParams(inertia=[list(r) for r in tensors[inertia]], radius=radius)
    return SatelliteParams(hub=hub, beams=beams)


# --- validation --------------------------------------------------------------------------------------------
def _positive(value: float, name: str):
    if not np.isfinite(value) or value <= 0:
        raise ParameterError(f"{name}: must be a positive finite number, got {value}")


def _unit_vector(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: must be a 3-vector, got {v}")
    if abs(np.linalg.norm(a) - 1.0) > 1e-9:
        raise ParameterError(f"{name}: must be a unit vector, |{v}| = {np.linalg.norm(a):.6g}")
    return a


def validate(p: SatelliteParams) -> None:
    """Raise ParameterError naming the first invalid field."""
    J = np.asarray(p.hub.inertia, dtype=float)
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        raise ParameterError("hub.inertia: must be a finite 3x3 matrix")
    if not np.allclose(J, J.T, atol=1e-12):
        raise ParameterError("hub.inertia: must be symmetric")
    if np.linalg.eigvalsh(J).min() <= 0:
        raise ParameterError(f"hub.inertia: must be positive definite, eigenvalues {np.linalg.eigvalsh(J)}")
    _positive(p.hub.mass, "hub.mass")
    if p.hub.radius < 0:
        raise ParameterError(f"hub.radius: must be >= 0, got {p.hub.radius}")
    _positive(p.wheels.torque_max, "wheels.torque_max")
    for name in ("pzt_noise_std", "attitude_noise_std", "rate_noise_std"):
        if getattr(p.sensors, name) < 0:
            raise ParameterError(f"sensors.{name}: must be >= 0")
    for name in ("impulse_duration", "random_bandwidth", "sine_frequency"):
        _positive(getattr(p.disturbances, name), f"disturbances.{name}")
    if not p.beams:
        raise ParameterError("beams: at least one beam is needed")
    names = [b.name for b in p.beams]
    if len(set(names)) != len(names):
        raise ParameterError(f"beams: names must be unique, got {names}")
    for i, b in enumerate(p.beams):
        where = f"beams[{i}]"
        for name in ("length", "width", "thickness", "youngs_modulus", "density"):
            _positive(getattr(b, name), f"{where}.{name}")
        if not 0 <= b.poisson < 0.5:
            raise ParameterError(f"{where}.poisson: must be in [0, 0.5), got {b.poisson}")
        if b.rigidity_model not in ("beam", "plate"):
            raise ParameterError(f"{where}.rigidity_model: 'beam' or 'plate', got {b.rigidity_model!r}")
        if not 1 <= b.n_modes <= 30:
            raise ParameterError(f"{where}.n_modes: must be 1..30, got {b.n_modes}")
        if not 0 <= b.damping_ratio < 1:
            raise ParameterError(f"{where}.damping_ratio: must be in [0, 1), got {b.damping_ratio}")
        if b.damping_model not in ("stiffness", "modal"):
            raise ParameterError(f"{where}.damping_model: 'stiffness' or 'modal', got {b.damping_model!r}")
        if len(b.root) != 3:
            raise ParameterError(f"{where}.root: must be a 3-vector")
        axis = _unit_vector(b.axis, f"{where}.axis")
        defl = _unit_vector(b.deflection, f"{where}.deflection")
        if abs(axis @ defl) > 1e-9:
            raise ParameterError(f"{where}.deflection: must be perpendicular to axis")
        if not b.load_profile or not np.all(np.isfinite(b.load_profile)):
            raise ParameterError(f"{where}.load_profile: needs at least one finite coefficient")
        for k, s in enumerate(b.force_stations):
            if not 0 <= s <= b.length:
                raise ParameterError(f"{where}.force_stations[{k}]: {s} m is off the beam [0, {b.length}]")
        for j, pz in enumerate(b.patches):
            pw = f"{where}.patches[{j}]"
            for name in ("width", "thickness", "youngs_modulus", "permittivity", "density"):
                _positive(getattr(pz, name), f"{pw}.{name}")
            if not (0 <= pz.start < pz.end <= b.length + 1e-12):
                raise ParameterError(f"{pw}: span [{pz.start}, {pz.end}] m must lie on the beam [0, {b.length}]")
            if pz.width > b.width:
                raise ParameterError(f"{pw}.width: {pz.width} m is wider than the beam ({b.width} m)")
            if not pz.voltage_min < pz.voltage_max:
                raise ParameterError(f"{pw}: voltage_min must be < voltage_max")
        spans = sorted((pz.start, pz.end) for pz in b.patches)
        for (a0, a1), (b0, _) in zip(spans, spans[1:]):
            if b0 < a1 - 1e-12:
                raise ParameterError(f"{where}.patches: spans [{a0}, {a1}] and [{b0}, ...] overlap")


# --- TOML ----------------------------------------------------------------------------------------------------
def _build(cls, data: Any, where: str):
    """Construct dataclass `cls` from plain data, rejecting unknown keys and wrong types by field name."""
    if not isinstance(data, dict):
        raise ParameterError(f"{where or 'parameters'}: expected a table, got {type(data).__name__}")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ParameterError(f"{where + '.' if where else ''}{unknown[0]}: unknown key (known: {sorted(names)})")
    kwargs = {}
    for key, value in data.items():
        kwargs[key] = _convert(hints[key], value, f"{where + '.' if where else ''}{key}")
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ParameterError(f"{where or 'parameters'}: {exc}") from None


def _convert(tp, value, where: str):
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    origin = get_origin(tp)
    if origin is list:
        if not isinstance(value, list):
            raise ParameterError(f"{where}: expected a list, got {value!r}")
        (item,) = get_args(tp)
        return [_convert(item, v, f"{where}[{k}]") for k, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ParameterError(f"{where}: expected a string, got {value!r}")
        return value
    raise ParameterError(f"{where}: unsupported type {tp}")


def from_dict(data: dict) -> SatelliteParams:
    """Parameters from plain data; missing sections take defaults, missing beams take `default_params()`'s."""
    data = dict(data)
    if "beams" not in data:
        data["beams"] = [dataclasses.asdict(b) for b in default_params().beams]
    return _build(SatelliteParams, data, "")


def read_toml(path: str | Path, error: type[Exception] = ParameterError, what: str = "parameter file") -> dict:
    """The table of a TOML file; a missing or malformed file raises `error` naming the file."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def load(path: str | Path) -> SatelliteParams:
    return from_dict(read_toml(path))


def save(params: SatelliteParams, path: str | Path) -> None:
    Path(path).write_text(tomli_w.dumps(params.to_dict()))
