"""FMU slave script: the PD baseline controller (controllers/pd.py), measurements in, commands out.

doStep(t, h) samples the measurements at t and outputs the saturated command held over [t, t + h). The module
name is unique among the FMU scripts (pythonfmu#228).
"""
from pythonfmu import Fmi2Variability

from flexsat.controllers.pd import PDController, PDGains
from flexsat.fmus import adapter


def pd_options(default: PDGains) -> dict[str, adapter.Option]:
    """The PD gains as FMU options, starting at `default` (also used by fmus/pd_pareto_fmu.py)."""
    return {
        "pzt_kp": adapter.Option(default.pzt_kp, "1", "PZT proportional gain [V/V]"),
        "pzt_kd": adapter.Option(default.pzt_kd, "s", "PZT derivative gain [V/(V/s)]"),
        "attitude_kp": adapter.Option(default.attitude_kp, "N.m/rad", "attitude proportional gain"),
        "attitude_kd": adapter.Option(default.attitude_kd, "N.m.s/rad", "attitude derivative gain"),
        "derivative_filter": adapter.Option(default.derivative_filter, "s", "sensor-rate filter time constant"),
    }


class FlexsatPDController(adapter.BlockSlave):
    description = "flexsat PD baseline: collocated PD on each PZT, attitude PD on the reaction wheels"
    output_variability = Fmi2Variability.discrete
    options = pd_options(PDGains())

    @staticmethod
    def make_block(params, options):
        return PDController(params, PDGains(**options))
