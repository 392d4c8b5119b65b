"""FMU slave script: the PD baseline tuned on its effort (controllers/tuning.py PARETO_PD, the lowest RMS tip on
the Pareto front of RMS tip against RMS voltage with at most 10 % of the samples at a voltage bound). The
controller of fmus/pd_fmu.py with those gains as the defaults of its options. The module name is unique among
the FMU scripts (pythonfmu#228).
"""
from pythonfmu import Fmi2Variability

from flexsat.controllers.pd import PDController, PDGains
from flexsat.controllers.tuning import PARETO_PD
from flexsat.fmus import adapter
from flexsat.fmus.pd_options import pd_options


class FlexsatParetoPDController(adapter.BlockSlave):
    description = ("flexsat PD baseline tuned on the Pareto front of RMS tip against RMS voltage (at most 10 % of "
                   "samples at a voltage bound)")
    output_variability = Fmi2Variability.discrete
    options = pd_options(PARETO_PD)

    @staticmethod
    def make_block(params, options):
        return PDController(params, PDGains(**options))
