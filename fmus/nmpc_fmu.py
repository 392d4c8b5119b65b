"""FMU slave script: the LTV-MPC ("NMPC") controller with its Kalman filter (controllers/nmpc.py).

Measurements in, commands out; doStep(t, h) runs one controller sample. get/set FMU state saves the whole
controller (estimate, covariance, wheel momentum, plan, warm start, linearisation, counters) through
`Block.get_state`. The module name is unique among the FMU scripts (pythonfmu#228).
"""
from pythonfmu import Fmi2Variability

from flexsat.controllers.nmpc import NMPCController, NMPCSettings
from flexsat.fmus import adapter

_DEFAULT = NMPCSettings()


class FlexsatNMPCController(adapter.BlockSlave):
    description = "flexsat LTV-MPC (the paper's NMPC) with a Kalman filter on the coupled ROM"
    output_variability = Fmi2Variability.discrete
    options = {
        "fast_solver": adapter.Option(_DEFAULT.solver == "daqp", None,
                                      "true: DAQP (fast path); false: cvxpy + Clarabel"),
        "terminal_cost": adapter.Option(_DEFAULT.terminal_cost, None, "DARE terminal cost on the last state"),
        "relinearize_tol": adapter.Option(float(_DEFAULT.relinearize_tol), None,
                                          "re-linearise beyond this scaled-state distance (0: every sample)"),
    }

    @staticmethod
    def make_block(params, options):
        settings = NMPCSettings(solver="daqp" if options["fast_solver"] else "clarabel",
                                terminal_cost=options["terminal_cost"],
                                relinearize_tol=options["relinearize_tol"])
        return NMPCController(params, settings)
