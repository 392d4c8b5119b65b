"""The PD baseline's control law, defined once (CasADi), for the Python controller and the C FMU.

    pd_law(n_pzt) -> casadi.Function "pd_law"
        (y, s_prev, s_rate, has_prev, gains, command_min, command_max, h) -> (command, s_prev_next, s_rate_next)

One sample at time t with the measurements y = [s (n_pzt sensor voltages [V]), q (4), omega (3) [rad/s]], the
previous sample s_prev [V], the filtered sensor rate s_rate [V/s] and has_prev (1 once a previous sample exists,
else 0), over the hold interval h [s]:

    a         = h / (T_f + h)
    ds/dt    <- (1 - a) ds/dt + a (s - s_prev) / h        (only if has_prev; else ds/dt is kept)
    V_j       = sat(-k_p s_j - k_d ds_j/dt)                [V]
    tau_w     = sat(-K_p,att 2 sign(q0) q_vec - K_d,att omega)      [N m],  sign(0) = 1
    s_prev   <- s

gains = [pzt_kp, pzt_kd, attitude_kp, attitude_kd, derivative_filter] (GAIN_NAMES, the fields of PDGains) and
sat clips to [command_min, command_max] elementwise (the n_pzt voltages, then the 3 wheel torques).
controllers/pd.py evaluates it (compiled from its generated C where gcc exists, core/casadi_c.callable_function,
else on CasADi's evaluator); fmus/c/pd_controller_spec.py puts the same generated C (`c_source`) into the C FMU.
"""
from __future__ import annotations

import functools

import casadi as ca

from flexsat.core.casadi_c import c_source

GAIN_NAMES = ("pzt_kp", "pzt_kd", "attitude_kp", "attitude_kd", "derivative_filter")


@functools.lru_cache(maxsize=None)
def pd_law(n_pzt: int) -> ca.Function:
    y = ca.SX.sym("y", n_pzt + 7)
    s_prev, s_rate = ca.SX.sym("s_prev", n_pzt), ca.SX.sym("s_rate", n_pzt)
    has_prev, h = ca.SX.sym("has_prev"), ca.SX.sym("h")
    gains = ca.SX.sym("gains", len(GAIN_NAMES))
    c_min, c_max = ca.SX.sym("command_min", n_pzt + 3), ca.SX.sym("command_max", n_pzt + 3)
    kp, kd, att_kp, att_kd, t_f = (gains[k] for k in range(len(GAIN_NAMES)))
    s, q, w = y[:n_pzt], y[n_pzt:n_pzt + 4], y[n_pzt + 4:n_pzt + 7]
    a = h / (t_f + h)
    filtered = (1 - a) * s_rate + a * (s - s_prev) / h
    rate = ca.if_else(has_prev > 0, filtered, s_rate)
    sign = ca.if_else(q[0] < 0, -1.0, 1.0)
    raw = ca.vertcat(-kp * s - kd * rate, -att_kp * (2.0 * sign * q[1:]) - att_kd * w)
    command = ca.fmin(ca.fmax(raw, c_min), c_max)
    return ca.Function("pd_law", [y, s_prev, s_rate, has_prev, gains, c_min, c_max, h], [command, s, rate],
                       ["y", "s_prev", "s_rate", "has_prev", "gains", "command_min", "command_max", "h"],
                       ["command", "s_prev_next", "s_rate_next"])


def pd_law_source(n_pzt: int) -> str:
    """The generated C of pd_law(n_pzt) (function `pd_law`, with `pd_law_work` for its work sizes)."""
    return c_source([pd_law(n_pzt)])
