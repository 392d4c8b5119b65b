"""The NARX controller (controllers/narx/controller.py) as a C FMU: variables, sizes and the trained network as a
resource (built by fmus/c/build.py).

Same ports (core/ports.py), option names, units and descriptions (fmus/narx_fmu.py: horizon, effort_weight,
move_weight, adaptation) and parameter names (fmus/parameters.py) as the Python narx_controller FMU. Settable: the
inverse's horizon and weights and the command limits (voltage_min, voltage_max per patch, torque_max); every other
parameter of the set is a constant. Online adaptation is off: `adaptation` is a constant false that names the
Python FMU, which has it. The network is not compiled in: resources/narx_model.bin (controllers/narx/
plain_format.py) is read at instantiation, so the binaries of one parameter set serve every retrained model.
The control law is written in C in narx_controller.c (tests/test_c_narx.py holds it to the Python controller).
"""
from __future__ import annotations

from pathlib import Path

from flexsat.controllers.base import Controller
from flexsat.controllers.narx.design import MODEL_FILE
from flexsat.controllers.narx.inverse import InverseSettings, NARXInverse
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.plain_format import model_bytes
from flexsat.controllers.pd import PDGains
from flexsat.controllers.pd_law import pd_law_source
from flexsat.core import params as parameters
from flexsat.core import ports
from flexsat.fmus.narx_fmu import FlexsatNarxController

from .build import CFMUBuildError, ModelSpec, Variable
from .pd_controller_spec import controller_ports, limit_data, parameter_set_variables

STATIC_SOURCES = ("flexsat_fmi2.c", "flexsat_fmi2.h", "box_lsq.c", "box_lsq.h", "plain_arrays.c", "plain_arrays.h",
                  "pd_law.h", "narx_controller.c", "narx_controller.h")
RESOURCE = "narx_model.bin"          # resources/<RESOURCE>: the network (controllers/narx/plain_format.py)
MAX_HORIZON = 500                    # [samples]: the work memory is allocated for this horizon at instantiation
MAX_LAGS = 8                         # output and input lags the state's lag buffers hold
MAX_HIDDEN = 4096                    # hidden neurons a network file may have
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


def narx_controller_spec(params: parameters.SatelliteParams | None, design: dict[str, Path]) -> ModelSpec:
    params = params or parameters.default_params()
    model = load_model(params, design)
    variables = controller_ports(params) + option_variables() + parameter_set_variables(params, "NARX controller")
    reals = [v.name for v in variables if v.type == "Real"]
    integers = [v.name for v in variables if v.type == "Integer"]
    n_pzt, attitude = params.n_patches, PDGains()
    defines = dict(NPZT=n_pzt, VR_INPUT0=0, VR_OUTPUT0=n_pzt + 7, VR_HORIZON=integers.index("horizon"),
                   VR_EFFORT_WEIGHT=reals.index("effort_weight"), VR_MOVE_WEIGHT=reals.index("move_weight"),
                   VR_TORQUE_MAX=reals.index("params.wheels.torque_max"),
                   NARX_MAX_HORIZON=MAX_HORIZON, NARX_MAX_LAGS=MAX_LAGS, NARX_MAX_HIDDEN=MAX_HIDDEN,
                   NARX_ITERATIONS=InverseSettings().iterations, NARX_BACKTRACKS=NARXInverse.backtracks,
                   NARX_DELTA=repr(NARXInverse.delta), NARX_SAMPLE_TIME=repr(Controller.sample_time),
                   NARX_ATTITUDE_KP=repr(float(attitude.attitude_kp)),
                   NARX_ATTITUDE_KD=repr(float(attitude.attitude_kd)),
                   NARX_DERIVATIVE_FILTER=repr(float(attitude.derivative_filter)),
                   NARX_MODEL_FILE=f'"{RESOURCE}"')
    return ModelSpec(
        identifier="narx_controller",
        description=(f"{FlexsatNarxController.description} (C; the trained network is read from "
                     f"resources/{RESOURCE}; online adaptation is off: {PYTHON_FMU} adapts)"),
        sources=STATIC_SOURCES, generated={"narx_data.c": limit_data(variables, "narx_controller"),
                                           "pd_law.c": pd_law_source(n_pzt)},
        variables=variables, defines=defines, model_header="narx_controller.h",
        resources={RESOURCE: model_bytes(model)}, fixed_step=True)
