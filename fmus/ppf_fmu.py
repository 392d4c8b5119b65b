"""FMU slave script: positive position feedback on each collocated PZT patch (controllers/ppf.py), tuned on the
coupled ROM of the FMU's parameter set; attitude PD on the wheels. A fixed-step block (the filters are discretised
at the sample time, the FMU's communication step). The module name is unique among the FMU scripts
(pythonfmu#228).
"""
from pythonfmu import Fmi2Variability

from flexsat.controllers.pd import PDGains
from flexsat.controllers.ppf import PPFController, PPFSettings
from flexsat.fmus import adapter

_DEFAULT = PPFSettings()


class FlexsatPPFController(adapter.BlockSlave):
    description = "flexsat PPF: second-order positive position feedback per PZT patch, tuned to the ROM's modes"
    output_variability = Fmi2Variability.discrete
    options = {
        "n_target": adapter.Option(_DEFAULT.n_target, None, "target modes: the ROM's lowest free-floating modes"),
        "filter_damping": adapter.Option(_DEFAULT.filter_damping, "1", "PPF filter damping ratio zeta_f"),
        "gain_margin": adapter.Option(_DEFAULT.gain_margin, "1", "static loop gain kappa of each pair (< 1)"),
        "attitude_kp": adapter.Option(_DEFAULT.attitude.attitude_kp, "N.m/rad", "attitude proportional gain"),
        "attitude_kd": adapter.Option(_DEFAULT.attitude.attitude_kd, "N.m.s/rad", "attitude derivative gain"),
    }

    @staticmethod
    def make_block(params, options):
        attitude = PDGains(0.0, 0.0, options["attitude_kp"], options["attitude_kd"])
        return PPFController(params, PPFSettings(options["n_target"], options["filter_damping"],
                                                 options["gain_margin"], attitude))
