"""FMU slave script: the NMPC with its design model identified online (controllers/adaptive_nmpc.py).

Built with its design step's file: `build_fmu("adaptive_nmpc_controller", out, resources={DESIGN_FILE: path})`
(controllers/adaptive_nmpc.py design_files: the bank of candidate beam stiffnesses and the ones whose own NMPC
passed the design-time check). Measurements in, commands out; doStep(t, h) runs one controller sample. FMU
get/set state carries every candidate's NMPC and filter, the evidence and the candidate in force
(AdaptiveNMPC.get_state). The module name is unique among the FMU scripts (pythonfmu#228).
"""
from pathlib import Path

from pythonfmu import Fmi2Variability

from flexsat.controllers.adaptive_nmpc import DESIGN_FILE, AdaptationSettings, AdaptiveNMPC, load_design
from flexsat.fmus import adapter

_DEFAULT = AdaptationSettings()


class FlexsatAdaptiveNMPCController(adapter.BlockSlave):
    description = ("flexsat adaptive NMPC: the LTV-MPC on the most likely of a bank of beam-stiffness candidates "
                   "(multiple-model adaptive estimation)")
    output_variability = Fmi2Variability.discrete
    options = {
        "adaptation": adapter.Option(_DEFAULT.enabled, None, "identify the design model online (false: the "
                                                             "nominal NMPC)"),
        "memory": adapter.Option(_DEFAULT.memory, "s", "forgetting time of each candidate's evidence"),
        "switch_margin": adapter.Option(_DEFAULT.switch_margin, None,
                                        "log-likelihood lead a candidate needs over the one in force"),
        "start_time": adapter.Option(_DEFAULT.start_time, "s", "no change of design model before"),
    }

    def make_block(self, params, options):
        settings = AdaptationSettings(memory=options["memory"], switch_margin=options["switch_margin"],
                                      start_time=options["start_time"], enabled=options["adaptation"])
        return AdaptiveNMPC(params, adaptation=load_design(Path(self.resources) / DESIGN_FILE, settings))
