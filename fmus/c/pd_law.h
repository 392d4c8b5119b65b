/* The generated PD law (pd_law.c: CasADi's C of controllers/pd_law.py, the one definition of the law), used by the
 * PD controller C FMU and, for the wheel torques, by the NARX controller C FMU. */
#ifndef FLEXSAT_PD_LAW_H
#define FLEXSAT_PD_LAW_H

typedef long long int casadi_int_t;
/* (y, s_prev, s_rate, has_prev, gains, command_min, command_max, h) -> (command, s_prev_next, s_rate_next) */
int pd_law(const double **arg, double **res, casadi_int_t *iw, double *w, int mem);
int pd_law_work(casadi_int_t *sz_arg, casadi_int_t *sz_res, casadi_int_t *sz_iw, casadi_int_t *sz_w);

#endif
