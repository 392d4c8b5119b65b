"""FMU slave script: LQG (steady-state Kalman filter + LQR on the coupled ROM, controllers/lqg.py), the
unconstrained limit of the NMPC with its weights; the bounds applied by saturation. A fixed-step block (designed
at the sample time, the FMU's communication step). The module name is unique among the FMU scripts
(pythonfmu#228).
"""
from dataclasses import replace

from pythonfmu import Fmi2Variability

from flexsat.controllers.lqg import LQGController
from flexsat.controllers.nmpc import NMPCWeights
from flexsat.fmus import adapter

_DEFAULT = NMPCWeights()


class FlexsatLQGController(adapter.BlockSlave):
    description = "flexsat LQG: steady-state Kalman filter and LQR on the coupled ROM, saturated at the bounds"
    output_variability = Fmi2Variability.discrete
    options = {
        "pzt_weight": adapter.Option(_DEFAULT.pzt, "1", "LQR weight on (V / V_max)^2"),
        "pzt_rate_weight": adapter.Option(_DEFAULT.pzt_rate, "1", "LQR weight on (Delta V / V_max)^2"),
        "tip_weight": adapter.Option(_DEFAULT.tip, "1", "LQR weight on (tip / tip_ref)^2"),
    }

    @staticmethod
    def make_block(params, options):
        weights = replace(NMPCWeights(), pzt=options["pzt_weight"], pzt_rate=options["pzt_rate_weight"],
                          tip=options["tip_weight"])
        return LQGController(params, weights)
