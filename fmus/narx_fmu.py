"""FMU slave script: the NARX-NND controller (controllers/narx/controller.py), measurements in, commands out.

Built with its trained model: `build_fmu("narx_controller", out, resources={"narx_model.pt": model_file,
"narx_nnd.pt": discriminator_file})` (the discriminator file is optional; without it, or with the option
`adaptation` false, the controller runs without online updates; with it, the adaptation moves the weights along
the model family stored in that file, controllers/narx/family.py, docs/narx.md). doStep(t, h) samples the measurements at t and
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
from flexsat.controllers.narx.family import FamilyAdapter, load_family
from flexsat.controllers.narx.model import NARXModel
from flexsat.controllers.narx.nnd import load_discriminator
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
            disc, mean, std, _ = load_discriminator(resources / NND_FILE)
            family = load_family(resources / NND_FILE)
            if family is None:
                raise ValueError(f"narx_controller FMU: resources/{NND_FILE} holds no model family for the online "
                                 f"adaptation (a design older than the family adaptation): rebuild the FMU from a "
                                 f"new design, or set the parameter adaptation = false")
            adapt = FamilyAdapter(model, family, disc, mean, std)
        return NARXController(params, model, inverse, adapter=adapt)
