/* The NARX controller C FMU: its state (model_config.h defines NPZT, NARX_MAX_LAGS and the value references
 * first). Everything a step changes is here, in fixed-size arrays, so that the scaffold's state copy and
 * serialisation carry the lag buffers; the network (read at instantiation) is in the model's work memory. */
#ifndef FLEXSAT_NARX_CONTROLLER_H
#define FLEXSAT_NARX_CONTROLLER_H

#include "pd_law.h"

typedef struct {
    double command[NPZT + 3];                 /* the last command: PZT voltages [V], wheel torques [N m] */
    double y_lags[NARX_MAX_LAGS * NPZT];      /* sensor voltages y(t), y(t-1), ... newest first [V] */
    double s_past[NARX_MAX_LAGS * NPZT];      /* applied voltages S(t-1), S(t-2), ... newest first [V] */
    int started;                              /* a first measurement has filled the output lags */
    double pd_s_prev[NPZT], pd_s_rate[NPZT];  /* the attitude PD's sensor memory (pd_law; its PZT gains are 0) */
    int pd_has_prev;
    double nnd_y[NARX_MAX_WINDOW * NPZT];     /* the discriminator's window, chronological: y(k) [V] */
    double nnd_s[NARX_MAX_WINDOW * NPZT];     /* and the S(k) applied after it [V] (the newest: 0, unknown) */
    int nnd_count;                            /* pairs observed */
} ModelState;

extern const unsigned VR_VOLTAGE_MIN[NPZT];   /* params.beams[i].patches[j].voltage_min, per patch */
extern const unsigned VR_VOLTAGE_MAX[NPZT];

#endif
