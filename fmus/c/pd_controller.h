/* The PD controller C FMU: its state (model_config.h defines NPZT and the value references first) and the
 * generated law it calls (pd_law.c: CasADi's C of controllers/pd_law.py, the one definition of the law). */
#ifndef FLEXSAT_PD_CONTROLLER_H
#define FLEXSAT_PD_CONTROLLER_H

#include "pd_law_eval.h"

typedef struct {
    double s_prev[NPZT];     /* sensor voltages of the previous sample [V] */
    double s_rate[NPZT];     /* filtered sensor rate [V/s] */
    int has_prev;            /* a previous sample exists */
} ModelState;

extern const unsigned VR_VOLTAGE_MIN[NPZT];   /* params.beams[i].patches[j].voltage_min, per patch (pd_data.c) */
extern const unsigned VR_VOLTAGE_MAX[NPZT];

#endif
