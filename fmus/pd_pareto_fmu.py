"""FMU slave script: the PD baseline tuned on its effort (controllers/tuning.py PARETO_PD, the lowest RMS tip on
the Pareto front of RMS tip against RMS voltage with at most 10 % of the samples at a voltage bound). The same
controller as fmus/pd_fmu.py with those gains as its defaults. The module name is unique among the FMU scripts
(pythonfmu#228).
"""
from flexsat.controllers.tuning import PARETO_PD
from flexsat.fmus.pd_fmu import FlexsatPDController, pd_options


class FlexsatParetoPDController(FlexsatPDController):
    description = ("flexsat PD baseline tuned on the Pareto front of RMS tip against RMS voltage (at most 10 % of "
                   "samples at a voltage bound)")
    options = pd_options(PARETO_PD)
