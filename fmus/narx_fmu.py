"""FMU slave script: the NARX-NND controller (controllers/narx/controller.py), measurements in, commands out.

Built with its trained model: `build_fmu("narx_controller", out, resources={"narx_model.pt": model_file,
"narx_nnd.pt": discriminator_file})` (the discriminator is optional; without it, or with the option
`adaptation` false, the controller runs without online updates). doStep(t, h) samples the measurements at t and
outputs the saturated command held over [t, t + h). FMU get/set state carries the lag buffers, the attitude
filter, the adaptation window, the LM damping and the adapted weights (NARXController.get_state). The module
name is unique among the FMU scripts (pythonfmu#228).
"""
from pathlib import Path

from pythonfmu import Fmi2Variability

from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE as _DEFAULT
from flexsat.controllers.narx.design import MODEL_FILE, NND_FILE
from flexsat.controllers.narx.inverse import InverseSettings
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.nnd import OnlineAdapter, load_discriminator
from flexsat.fmus import adapter


class FlexsatNarxController(adapter.BlockSlave):
    description = "flexsat NARX-NND controller: NARX inverse on the PZTs, attitude PD on the wheels"
    output_variability = Fmi2Variability.discrete
    options = {
        "horizon": adapter.Option(_DEFAULT.horizon, description="inverse horizon [samples]"),
        "effort_weight": adapter.Option(_DEFAULT.effort_weight, "V2", "weight of (S / S_max)^2"),
        "move_weight": adapter.Option(_DEFAULT.move_weight, "V2", "weight of ((S - S_prev) / S_max)^2"),
        "adaptation": adapter.Option(True, description="online NND updates (needs resources/narx_nnd.pt)"),
    }

    def make_block(self, params, options):
        resources = Path(self.resources)
        model = NARXModel.load(resources / MODEL_FILE)
        inverse = InverseSettings(horizon=options["horizon"], effort_weight=options["effort_weight"],
                                  move_weight=options["move_weight"])
        adapt = None
        if options["adaptation"] and (resources / NND_FILE).exists():
            disc, mean, std, nnd = load_discriminator(resources / NND_FILE)
            adapt = OnlineAdapter(model, disc, mean, std, nnd)
        return NARXController(params, model, inverse, adapter=adapt)
