"""The NARX controller (controllers/narx/controller.py) as a C FMU: variables, sizes and the trained network as a
resource (built by fmus/c/build.py).

Same ports (core/ports.py), option names, units and descriptions (fmus/narx_fmu.py: horizon, effort_weight,
move_weight, adaptation) and parameter names (fmus/parameters.py) as the Python narx_controller FMU. Settable: the
inverse's horizon and weights and the command limits (voltage_min, voltage_max per patch, torque_max); every other
parameter of the set is a constant. Online adaptation is off: `adaptation` is a constant false that names the
Python FMU, which has it; with the design's discriminator (resources/narx_nnd.bin) its probability is computed
as in nnd.py and readable as the local variable nnd_probability. The network is not compiled in: resources/narx_model.bin (controllers/narx/
plain_format.py) is read at instantiation, so the binaries of one parameter set serve every retrained model.
The network's rollout and inverse are controllers/narx/narx_network.c and box_lsq.c, the C that the Python
inverse runs too (controllers/narx/native.py); narx_controller.c adds the lags, the discriminator and the attitude
PD (tests/test_c_narx.py holds the FMU to the Python controller).
"""
from __future__ import annotations

from pathlib import Path

from flexsat.controllers.base import Controller
from flexsat.controllers.narx.design import MODEL_FILE, NND_FILE
from flexsat.controllers.narx.inverse import InverseSettings, NARXInverse
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.native import NETWORK_SOURCES
from flexsat.controllers.narx.nnd import load_discriminator
from flexsat.controllers.narx.plain_format import discriminator_bytes, model_bytes
from flexsat.controllers.pd import PDGains
from flexsat.controllers.pd_law import pd_law_source
from flexsat.core import params as parameters
from flexsat.core import ports
from flexsat.fmus.narx_fmu import FlexsatNarxController

from .build import CFMUBuildError, ModelSpec, Variable
from .pd_controller_spec import controller_ports, limit_data, parameter_set_variables

STATIC_SOURCES = ("flexsat_fmi2.c", "flexsat_fmi2.h", *NETWORK_SOURCES, "plain_arrays.c", "plain_arrays.h",
                  "pd_law.h", "narx_controller.c", "narx_controller.h")
RESOURCE = "narx_model.bin"          # resources/<RESOURCE>: the network (controllers/narx/plain_format.py)
NND_RESOURCE = "narx_nnd.bin"        # resources/<NND_RESOURCE>: the discriminator, if the design has one
MAX_HORIZON = 500                    # [samples]: the work memory is allocated for this horizon at instantiation
MAX_LAGS = 8                         # output and input lags the state's lag buffers hold
MAX_HIDDEN = 4096                    # hidden neurons a network file may have
MAX_CHECK = 256                      # discriminator check horizon H_c [samples] the state's window holds
PYTHON_FMU = "the Python narx_controller FMU (flexsat build-fmus --only narx_controller)"


def option_variables() -> list[Variable]:
    """horizon, effort_weight, move_weight as in the Python FMU; adaptation a constant false (not implemented)."""
    options = FlexsatNarxController.options
    variables = []
    for name in ("horizon", "effort_weight", "move_weight"):
        o = options[name]
        if isinstance(o.start, int):
            variables.append(Variable(name, "Integer", "parameter", o.start, o.description, None, 1, MAX_HORIZON))
        else:
            variables.append(Variable(name, "Real", "parameter", float(o.start), o.description, o.unit, 0.0))
    variables.append(Variable("adaptation", "Boolean", "constant", False,
                              f"online NND updates: off in this C FMU (a constant); {PYTHON_FMU} has them"))
    return variables


def load_model(params: parameters.SatelliteParams, design: dict[str, Path]) -> NARXModel:
    """The trained network of the design step's files, checked against the satellite's PZT sensors."""
    if MODEL_FILE not in design:
        raise CFMUBuildError(f"narx_controller: the design files {sorted(design)} have no {MODEL_FILE}")
    model = NARXModel.load(design[MODEL_FILE])
    sensors = [ports.sensor(i + 1, j + 1) for i, j, _ in params.patches()]
    if list(model.config.output_names) != sensors:
        raise CFMUBuildError(f"narx_controller: {design[MODEL_FILE]} predicts {model.config.output_names}, this "
                             f"satellite's PZT sensors are {sensors}")
    if model.config.max_lag > MAX_LAGS or model.config.hidden > MAX_HIDDEN:
        raise CFMUBuildError(f"narx_controller: {design[MODEL_FILE]}: lags {model.config.output_lags}/"
                             f"{model.config.input_lags} and {model.config.hidden} neurons; the C FMU holds at most "
                             f"{MAX_LAGS} lags and {MAX_HIDDEN} neurons")
    return model


def nnd_probability() -> Variable:
    return Variable("nnd_probability", "Real", "local", 0.0,
                    f"the discriminator's probability that the recent input-output pairs disagree with the network "
                    f"(nnd.py), every check_interval samples once its window is full; a diagnostic: no update "
                    f"follows (adaptation off). 0 before, and without resources/{NND_RESOURCE}", "1", discrete=True)


def narx_controller_spec(params: parameters.SatelliteParams | None, design: dict[str, Path]) -> ModelSpec:
    params = params or parameters.default_params()
    model = load_model(params, design)
    variables = (controller_ports(params) + option_variables() + [nnd_probability()]
                 + parameter_set_variables(params, "NARX controller"))
    reals = [v.name for v in variables if v.type == "Real"]
    integers = [v.name for v in variables if v.type == "Integer"]
    n_pzt, attitude = params.n_patches, PDGains()
    defines = dict(NPZT=n_pzt, VR_INPUT0=0, VR_OUTPUT0=n_pzt + 7, VR_HORIZON=integers.index("horizon"),
                   VR_EFFORT_WEIGHT=reals.index("effort_weight"), VR_MOVE_WEIGHT=reals.index("move_weight"),
                   VR_TORQUE_MAX=reals.index("params.wheels.torque_max"),
                   VR_NND_PROBABILITY=reals.index("nnd_probability"), NARX_MAX_CHECK=MAX_CHECK,
                   NARX_MAX_WINDOW=MAX_LAGS + MAX_CHECK, NARX_NND_FILE=f'"{NND_RESOURCE}"',
                   NARX_MAX_HORIZON=MAX_HORIZON, NARX_MAX_LAGS=MAX_LAGS, NARX_MAX_HIDDEN=MAX_HIDDEN,
                   NARX_ITERATIONS=InverseSettings().iterations, NARX_BACKTRACKS=NARXInverse.backtracks,
                   NARX_SAMPLE_TIME=repr(Controller.sample_time),
                   NARX_ATTITUDE_KP=repr(float(attitude.attitude_kp)),
                   NARX_ATTITUDE_KD=repr(float(attitude.attitude_kd)),
                   NARX_DERIVATIVE_FILTER=repr(float(attitude.derivative_filter)),
                   NARX_MODEL_FILE=f'"{RESOURCE}"')
    resources = {RESOURCE: model_bytes(model)}
    if NND_FILE in design:
        disc, mean, std, nnd = load_discriminator(design[NND_FILE])
        if nnd.check_horizon > MAX_CHECK:
            raise CFMUBuildError(f"narx_controller: {design[NND_FILE]}: check_horizon {nnd.check_horizon} > "
                                 f"{MAX_CHECK}, the window the C FMU holds")
        resources[NND_RESOURCE] = discriminator_bytes(disc, mean, std, nnd)
    return ModelSpec(
        identifier="narx_controller",
        description=(f"{FlexsatNarxController.description} (C; the trained network is read from "
                     f"resources/{RESOURCE}; online adaptation is off: {PYTHON_FMU} adapts)"),
        sources=STATIC_SOURCES, generated={"narx_data.c": limit_data(variables, "narx_controller"),
                                           "pd_law.c": pd_law_source(n_pzt)},
        variables=variables, defines=defines, model_header="narx_controller.h",
        resources=resources, fixed_step=True)
