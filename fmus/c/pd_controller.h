/* The PD controller C FMU: its state (model_config.h defines NPZT and the value references first) and the
 * generated law it calls (pd_law.c: CasADi's C of controllers/pd_law.py, the one definition of the law). */
#ifndef FLEXSAT_PD_CONTROLLER_H
#define FLEXSAT_PD_CONTROLLER_H

typedef struct {
    double s_prev[NPZT];     /* sensor voltages of the previous sample [V] */
    double s_rate[NPZT];     /* filtered sensor rate [V/s] */
    int has_prev;            /* a previous sample exists */
} ModelState;

extern const unsigned VR_VOLTAGE_MIN[NPZT];   /* params.beams[i].patches[j].voltage_min, per patch (pd_data.c) */
extern const unsigned VR_VOLTAGE_MAX[NPZT];

typedef long long int casadi_int_t;
/* (y, s_prev, s_rate, has_prev, gains, command_min, command_max, h) -> (command, s_prev_next, s_rate_next) */
int pd_law(const double **arg, double **res, casadi_int_t *iw, double *w, int mem);
int pd_law_work(casadi_int_t *sz_arg, casadi_int_t *sz_res, casadi_int_t *sz_iw, casadi_int_t *sz_w);

#endif
