"""FMU slave script: the PD baseline controller (controllers/pd.py), measurements in, commands out.

doStep(t, h) samples the measurements at t and outputs the saturated command held over [t, t + h). The module
name is unique among the FMU scripts (pythonfmu#228).
"""
from pythonfmu import Fmi2Variability

from flexsat.controllers.pd import PDController, PDGains
from flexsat.fmus import adapter
from flexsat.fmus.pd_options import pd_options


class FlexsatPDController(adapter.BlockSlave):
    description = "flexsat PD baseline: collocated PD on each PZT, attitude PD on the reaction wheels"
    output_variability = Fmi2Variability.discrete
    options = pd_options(PDGains())

    @staticmethod
    def make_block(params, options):
        return PDController(params, PDGains(**options))
