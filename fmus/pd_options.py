"""The PD controller's gains as FMU options, shared by the slave scripts of the PD FMUs (fmus/pd_fmu.py and
fmus/pd_pareto_fmu.py: the same controller with other default gains).

Not a slave script itself, and each script defines its own `make_block`: with pythonfmu 0.7.0 an FMU whose slave
class took `make_block` from another module (inherited from another script's class, or a function imported
here) segfaulted when it was instantiated a second time in the same process (measured; tests/test_fmus.py runs
each PD FMU twice in one process).
"""
from flexsat.controllers.pd import PDGains

from .adapter import Option


def pd_options(default: PDGains) -> dict[str, Option]:
    """The PD gains as FMU options, starting at `default`."""
    return {
        "pzt_kp": Option(default.pzt_kp, "1", "PZT proportional gain [V/V]"),
        "pzt_kd": Option(default.pzt_kd, "s", "PZT derivative gain [V/(V/s)]"),
        "attitude_kp": Option(default.attitude_kp, "N.m/rad", "attitude proportional gain"),
        "attitude_kd": Option(default.attitude_kd, "N.m.s/rad", "attitude derivative gain"),
        "derivative_filter": Option(default.derivative_filter, "s", "sensor-rate filter time constant"),
    }

