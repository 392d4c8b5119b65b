"""The ROM plant as a C FMU: its variables, generated sources and sizes (built by fmus/c/build.py).

Same ports (core/ports.py), option names (max_step, noise, seed) and parameter names (fmus/parameters.py) as the
Python FMU fmus/rom_plant_fmu.py. Settable: max_step, noise, seed, the three noise standard deviations of
`params.sensors` and the initial state (initial.*); every other parameter of the set is structural and appears
as a constant with its value. The equations are CasADi's C of plant/rom_equations.py (plant/rom_core.py).
"""
from __future__ import annotations

import numpy as np

from flexsat.core import params as parameters
from flexsat.core import ports
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_core import generate_source
from flexsat.plant.rom_plant import DEFAULT_MAX_STEP

from .. import parameters as flat_parameters
from .build import ModelSpec, Variable, _c_number

NOISE_STDS = ("pzt_noise_std", "attitude_noise_std", "rate_noise_std")
STATIC_SOURCES = ("flexsat_fmi2.c", "flexsat_fmi2.h", "flexsat_random.c", "flexsat_random.h", "phi_functions.c",
                  "phi_functions.h", "rom_plant.c", "rom_plant.h")


def state_names(rom: CoupledROM) -> list[tuple[str, str, str]]:
    """(name, unit, description) of each ROM state component, in StateLayout order, for initial.* parameters."""
    axes = ports.AXES
    modes = [(f"beam{i + 1}.mode{s + 1}", b.name, s + 1) for i, b in enumerate(rom.params.beams)
             for s in range(b.n_modes)]
    out = [(f"hub.position_{a}", "m", f"initial hub position, inertial {a}") for a in axes]
    out += [(f"hub.q{k}", "1", f"initial attitude quaternion component {k} (scalar first; normalised)")
            for k in range(4)]
    out += [(m, "kg0.5.m", f"initial modal coordinate {s} of {b}") for m, b, s in modes]
    out += [(f"hub.velocity_{a}", "m/s", f"initial hub velocity, body {a}") for a in axes]
    out += [(f"hub.rate_{a}", "rad/s", f"initial body angular rate about {a}") for a in axes]
    out += [(m + "_rate", "kg0.5.m/s", f"initial modal rate {s} of {b}") for m, b, s in modes]
    out += [(f"hub.wheel_momentum_{a}", "N.m.s", f"initial reaction-wheel momentum, body {a}") for a in axes]
    return out


def _array(name: str, values: np.ndarray) -> str:
    body = ",\n".join(", ".join(_c_number(v) for v in values[k:k + 4]) for k in range(0, len(values), 4))
    return f"const double {name}[{len(values)}] = {{\n{body}\n}};\n"


def rom_plant_spec(params: parameters.SatelliteParams | None = None) -> ModelSpec:
    params = params or parameters.default_params()
    rom = CoupledROM(params, compiled=False)
    dims = rom.dims
    sensor_names = {f"params.sensors.{n}" for n in NOISE_STDS}
    variables = [Variable(p.name, "Real", "input", 0.0, p.description, p.unit)
                 for p in ports.plant_input_ports(params)]
    variables += [Variable(p.name, "Real", "output", 0.0, p.description, p.unit)
                  for p in ports.plant_output_ports(params)]
    variables.append(Variable("max_step", "Real", "parameter", DEFAULT_MAX_STEP,
                              "integrator step bound (ETDRK4; a communication step is split into equal steps)",
                              "s", minimum=1e-9))
    units = {"pzt_noise_std": "V", "attitude_noise_std": "rad", "rate_noise_std": "rad/s"}
    for n in NOISE_STDS:
        variables.append(Variable(f"params.sensors.{n}", "Real", "parameter", float(getattr(params.sensors, n)),
                                  f"sensor noise standard deviation (parameter file key sensors.{n})", units[n],
                                  minimum=0.0))
    x0 = rom.initial_state()
    variables += [Variable(f"initial.{name}", "Real", "parameter", float(x0[k]), text, unit)
                  for k, (name, unit, text) in enumerate(state_names(rom))]
    for f in flat_parameters.flatten(params):
        if f.name not in sensor_names:
            variables.append(Variable(f.name, "Real", "constant", f.start,
                                      f"parameter file key {flat_parameters.toml_key(f.path)}; structural: fixed "
                                      f"at build time (flexsat build-fmus --config FILE)", f.unit))
    variables.append(Variable("seed", "Integer", "parameter", 0, "seed of the sensor-noise generator "
                              "(xoshiro256** + Box-Muller, sources/flexsat_random.h)"))
    variables.append(Variable("noise", "Boolean", "parameter", True,
                              "add the sensor noise of params.sensors.* to the measurements"))
    reals = [v.name for v in variables if v.type == "Real"]
    n_in = dims.n_u + dims.n_d
    defines = dict(NX=dims.n_x, NU=dims.n_u, ND=dims.n_d, NPZT=dims.n_pzt, NY=dims.n_y,
                   NP=rom.core.p.size, VR_INPUT0=0, VR_OUTPUT0=n_in,
                   VR_MAX_STEP=reals.index("max_step"),
                   VR_PZT_NOISE_STD=reals.index("params.sensors.pzt_noise_std"),
                   VR_ATTITUDE_NOISE_STD=reals.index("params.sensors.attitude_noise_std"),
                   VR_RATE_NOISE_STD=reals.index("params.sensors.rate_noise_std"),
                   VR_X0=reals.index("initial.hub.position_x"), IVR_SEED=0, BVR_NOISE=0)
    data = ("/* Generated by flexsat (fmus/c/rom_plant_spec.py): the ROM data of the parameter set this FMU was\n"
            " * built from (plant/rom_equations.py DataLayout) and the linear part A0 = df/dx at rest. */\n"
            '#include "flexsat_fmi2.h"\n\n' + _array("ROM_P", rom.core.p)
            + _array("ROM_A0", rom.linear_part().ravel(order="F")))
    return ModelSpec(
        identifier="rom_plant",
        description="flexsat coupled reduced-order model: free-floating hub + cantilever modes, PZT in/out (C)",
        sources=STATIC_SOURCES,
        generated={"rom_core.c": generate_source(dims, ("rom_step", "rom_outputs")), "rom_data.c": data},
        variables=variables, defines=defines, model_header="rom_plant.h")
