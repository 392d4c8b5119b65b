"""The satellite parameter set: one source of truth for the ROM, the truth plant, the FMUs and the reports.

Defaults are the paper's Table I; every value the paper leaves open is an assumption documented here and in
docs/model.md (section "Assumptions"). All quantities are SI: m, kg, s, N, V, Pa, F/m, rad.

A parameter set is loaded from / saved to TOML (`load`, `save`) by the schema loader (core/schema.py): the
field types and ranges below are the schema, checked on every construction, and every problem is reported
in one `ParameterError` that names the file and the field (``sat.toml: beams[0].patches[1].thickness:
expected a number > 0, found -0.0005``). Where the beams sit is said once, by each beam's `root`: the hub
has no radius of its own. A file without `[[beams]]` gets `default_params()`'s two beams; it may place
their roots with `[hub] radius` (the distance from the hub centre, default 0.25 m), which is not stored.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np

from .schema import NON_NEGATIVE, POSITIVE, Checked, ConfigError, Length, Problem, Range, Shape, build, problem
from .schema import read_toml as _read_toml

class ParameterError(ConfigError):
    """A parameter set is malformed; the message names the file and the field."""

    what = "parameter set"


class _Params(Checked):
    error = ParameterError


Positive = Annotated[float, POSITIVE]
NonNegative = Annotated[float, NON_NEGATIVE]
Vector3 = Annotated[list[float], Length(3)]

# Table I: "moments of inertia of satellite" [kg m^2]. Not a physical rigid body (see `consistent_inertia`).
PAPER_INERTIA = ((1.2, -0.05, -0.03), (-0.05, 3.02, -0.02), (-0.03, -0.02, 8.02))
# A physically consistent alternative: Table I with J_zz lowered to 4.0 so that the principal moments satisfy
# the triangle inequality; J_xx (the axis the beams' bending couples with) is unchanged.
CONSISTENT_INERTIA = ((1.2, -0.05, -0.03), (-0.05, 3.02, -0.02), (-0.03, -0.02, 4.0))
DEFAULT_RADIUS = 0.25                 # hub centre -> beam root of the default beams [m], assumption


@dataclass
class PatchParams(_Params):
    """One PZT patch bonded on the +deflection face of a beam, used as actuator and collocated sensor.

    Table I gives 0.1 m x 0.1 m x 0.5 mm patches at "(0.1, 0.1), (0.5, 0.1), (0.9, 0.1)"; read as patches whose
    spans along the beam start at 0.1, 0.5 and 0.9 m (see docs/model.md).
    """
    start: NonNegative                # y1, span start along the beam [m]
    end: Positive                     # y2, span end along the beam [m]
    width: Positive = 0.1             # b_p [m]
    thickness: Positive = 0.5e-3      # t_p [m]
    youngs_modulus: Positive = 6.9e10  # E_p [Pa] (Table I uses the beam's modulus)
    d31: float = -1.75e-10            # [m/V] (Table I prints V^-1: a unit error)
    permittivity: Positive = 1.5e-8   # eps33^T [F/m], PZT-5A (~1700 eps0); not in the paper
    voltage_min: float = -100.0       # [V], assumption: below the depolarisation field of a 0.5 mm patch
    voltage_max: float = 100.0        # [V]
    density: Positive = 7750.0        # rho_p [kg/m^3], PZT-5A class; not in the paper (assumption)
    structural: bool = True           # the patch's own mass and bending stiffness are part of the beam
                                      # (composite section over its span); False: the bare-beam model
                                      # (`SatelliteParams.bare`, `flexsat modes --bare`)

    def rules(self):
        if not self.start < self.end:
            yield problem("end", f"a span end > start = {self.start:g} m", self.end)
        if not self.voltage_min < self.voltage_max:
            yield problem("voltage_max", f"a voltage > voltage_min = {self.voltage_min:g} V", self.voltage_max)

    @property
    def length(self) -> float:
        return self.end - self.start

    @property
    def capacitance(self) -> float:
        """C_p = eps33 b_p l_p / t_p [F]."""
        return self.permittivity * self.width * self.length / self.thickness


@dataclass
class BeamParams(_Params):
    """One flexible appendage, clamped to the hub at `root`, along `axis`, bending along `deflection`.

    Vectors are in the hub (body) frame. The bending plane is spanned by `axis` and `deflection`.
    """
    name: str
    root: Vector3                     # clamp point on the hub [m]: the one place that says where the beam is
    axis: Vector3                     # unit vector along the undeformed beam
    deflection: Vector3               # unit vector of transverse deflection (perpendicular to axis)
    length: Positive = 1.0            # b_io [m]
    width: Positive = 0.3             # a_io [m]
    thickness: Positive = 2.0e-3      # h_io [m]
    youngs_modulus: Positive = 6.9e10  # E [Pa]
    density: Positive = 2700.0        # rho [kg/m^3]
    poisson: Annotated[float, Range(0.0, 0.5, open_high=True)] = 0.33   # nu
    rigidity_model: Literal["beam", "plate"] = "beam"   # "beam": EI = E w h^3/12; "plate": D w = E w h^3/(12 (1 - nu^2))
    n_modes: Annotated[int, Range(1, 30)] = 3          # cantilever modes kept in the ROM
    damping_ratio: Annotated[float, Range(0.0, 1.0, open_high=True)] = 0.005   # damping ratio zeta of the
                                      # first mode (assumption: 0.5 %, bare aluminium)
    damping_model: Literal["stiffness", "modal"] = "stiffness"   # "stiffness": zeta_s = zeta omega_s / omega_1
                                      # (Kelvin-Voigt bending damping, what the truth plant's ANCF element has);
                                      # "modal": zeta_s = zeta
    force_stations: list[float] = field(default_factory=lambda: [1.0])  # where point forces act [m]
    load_profile: Annotated[list[float], Length(minimum=1)] = field(default_factory=lambda: [1.0])
                                      # distributed load p(y, t) = p(t) s(y), s(y) = sum_k c_k (y/L)^k
                                      # (dimensionless; [1.0]: uniform); p(t) is the port beam{i}.distributed_load
                                      # [N/m]
    patches: list[PatchParams] = field(default_factory=list)

    def rules(self):
        for name in ("axis", "deflection"):
            norm = float(np.linalg.norm(getattr(self, name)))
            if abs(norm - 1.0) > 1e-9:
                yield problem(name, "a unit vector", found=f"{getattr(self, name)} of length {norm:.6g}")
        if abs(np.dot(self.axis, self.deflection)) > 1e-9:
            yield problem("deflection", f"a vector perpendicular to axis {self.axis}", self.deflection)
        for k, s in enumerate(self.force_stations):
            if not 0 <= s <= self.length:
                yield problem(f"force_stations[{k}]", f"a station on the beam [0, {self.length:g}] m", s)
        for j, pz in enumerate(self.patches):
            if pz.end > self.length + 1e-12:
                yield problem(f"patches[{j}].end", f"an end that lets the patch lie on the beam [0, {self.length:g}] m", pz.end)
            if pz.width > self.width:
                yield problem(f"patches[{j}].width", f"a patch no wider than the beam ({self.width:g} m)",
                              pz.width)
        order = sorted(range(len(self.patches)), key=lambda j: self.patches[j].start)
        for a, b in zip(order, order[1:]):
            if self.patches[b].start < self.patches[a].end - 1e-12:
                yield problem(f"patches[{b}].start", f"a span that does not overlap patches[{a}] "
                              f"[{self.patches[a].start:g}, {self.patches[a].end:g}] m", self.patches[b].start)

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
class HubParams(_Params):
    """Rigid central body; its centre of mass is the origin of the body frame. The beams' roots say where the
    beams are clamped (BeamParams.root): the hub has no radius of its own."""
    inertia: Annotated[list[list[float]], Shape(3, 3)] = field(
        default_factory=lambda: [list(r) for r in PAPER_INERTIA])   # [kg m^2]
    mass: Positive = 30.0             # [kg], assumption (not in the paper)

    def rules(self):
        J = np.asarray(self.inertia, dtype=float)
        if not np.allclose(J, J.T, atol=1e-12):
            yield problem("inertia", "a symmetric matrix", self.inertia)
        elif np.linalg.eigvalsh(J).min() <= 0:
            yield problem("inertia", "a positive definite matrix",
                          found=f"eigenvalues {np.round(np.linalg.eigvalsh(J), 6).tolist()}")


@dataclass
class WheelParams(_Params):
    """Reaction wheels, modelled as a torque source on the hub with a stored momentum."""
    torque_max: Positive = 0.2        # per axis [N m], assumption (small-satellite wheel class)


@dataclass
class SensorParams(_Params):
    pzt_noise_std: NonNegative = 0.05       # [V], paper section V.A
    attitude_noise_std: NonNegative = 1e-4  # [rad], star-tracker class, assumption
    rate_noise_std: NonNegative = 1e-4      # [rad/s], gyro class, assumption


@dataclass
class DisturbanceParams(_Params):
    """Defaults for the paper's disturbance scenarios (section V.A) where it leaves values open."""
    impulse_duration: Positive = 0.01       # [s]: a 5-20 N force must be a short pulse (see docs/model.md)
    random_std: NonNegative = 0.1           # [N], white noise std
    random_bandwidth: Positive = 5.0        # [Hz]
    sine_frequency: Positive = 1.0          # [Hz], paper range 0.5-2
    sine_amplitude: float = 0.5             # [N], paper range 0.2-1


@dataclass
class SatelliteParams(_Params):
    hub: HubParams = field(default_factory=HubParams)
    beams: list[BeamParams] = field(default_factory=list)
    wheels: WheelParams = field(default_factory=WheelParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    disturbances: DisturbanceParams = field(default_factory=DisturbanceParams)

    def rules(self):
        if not self.beams:
            yield Problem("beams", "at least one beam", "none")
        names = [b.name for b in self.beams]
        for k, name in enumerate(names):
            if name in names[:k]:
                yield problem(f"beams[{k}].name", f"a name no other beam has (names: {names})", name)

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


def default_params(inertia: str = "paper", n_modes: int = 3, radius: float = DEFAULT_RADIUS) -> SatelliteParams:
    """Table I satellite: two beams along +-y of the body frame, bending along z (couple with rotation about x).

    Args:
        inertia: "paper" (Table I, not a physical rigid body) or "consistent" (J_zz = 4.0).
        radius: distance from the hub centre to each beam's root [m] (the roots are where it is kept).
    """
    tensors = {"paper": PAPER_INERTIA, "consistent": CONSISTENT_INERTIA}
    if inertia not in tensors:
        raise ParameterError("<default_params>", [problem("inertia", f"a preset out of {sorted(tensors)}",
                                                          inertia)])
    beams = [BeamParams(name=f"beam{k + 1}", root=[0.0, sgn * radius, 0.0], axis=[0.0, sgn, 0.0],
                        deflection=[0.0, 0.0, 1.0], n_modes=n_modes, patches=paper_patches())
             for k, sgn in enumerate((1.0, -1.0))]
    return SatelliteParams(hub=HubParams(inertia=[list(r) for r in tensors[inertia]]), beams=beams)


def validate(p: SatelliteParams) -> None:
    """Raise ParameterError naming every invalid field of `p` (e.g. after changing a field in place)."""
    SatelliteParams(**{f.name: getattr(p, f.name) for f in dataclasses.fields(p)})


# --- TOML ----------------------------------------------------------------------------------------------------
# No appendage mount lies kilometres from the hub centre; beyond that the beams' m r^2 swamps the hub inertia
# and the coupled mass matrix is singular to double precision (a radius of 1e8 m failed the eigen-analysis).
MAX_ROOT_DISTANCE = 1.0e3             # [m]
_Radius = Annotated[float, Range(0.0, MAX_ROOT_DISTANCE)]


def from_dict(data: dict, source: str | Path = "<parameters>") -> SatelliteParams:
    """Parameters from plain data; missing sections take defaults, missing beams take `default_params()`'s
    (with their roots at `[hub] radius`, if given). Raises ParameterError naming `source` and every field."""
    if not isinstance(data, dict):
        raise ParameterError(source, [problem("", "a table of parameter sections", data)])
    data = dict(data)
    hub = data.get("hub")
    if isinstance(hub, dict) and "radius" in hub:
        data["hub"] = {k: v for k, v in hub.items() if k != "radius"}
        if "beams" in data:
            raise ParameterError(source, [problem(
                "hub.radius", "no radius beside [[beams]]: each beams[i].root places its beam", hub["radius"])])
        radius = build(_Radius, hub["radius"], source, "hub.radius", ParameterError)
        data["beams"] = [dataclasses.asdict(b) for b in default_params(radius=radius).beams]
    elif "beams" not in data:
        data["beams"] = [dataclasses.asdict(b) for b in default_params().beams]
    return build(SatelliteParams, data, source)


def read_toml(path: str | Path, error: type[ConfigError] = ParameterError, what: str = "parameter file") -> dict:
    """The table of a TOML file; a missing or malformed file raises `error` naming the file."""
    return _read_toml(path, error, what)


def load(path: str | Path) -> SatelliteParams:
    return from_dict(read_toml(path), path)


def save(params: SatelliteParams, path: str | Path) -> None:
    import tomli_w      # only for writing: an FMU that reads its parameter file does not need it

    Path(path).write_text(tomli_w.dumps(params.to_dict()))
