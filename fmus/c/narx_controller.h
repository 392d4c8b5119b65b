/* The NARX controller C FMU: its state (model_config.h defines NPZT, NARX_MAX_LAGS and the value references
 * first). Everything a step changes is here, in fixed-size arrays, so that the scaffold's state copy and
 * serialisation carry the lag buffers; the network (read at instantiation) is in the model's work memory. */
#ifndef FLEXSAT_NARX_CONTROLLER_H
#define FLEXSAT_NARX_CONTROLLER_H

typedef struct {
    double command[NPZT + 3];                 /* the last command: PZT voltages [V], wheel torques [N m] */
    double y_lags[NARX_MAX_LAGS * NPZT];      /* sensor voltages y(t), y(t-1), ... newest first [V] */
    double s_past[NARX_MAX_LAGS * NPZT];      /* applied voltages S(t-1), S(t-2), ... newest first [V] */
    int started;                              /* a first measurement has filled the output lags */
} ModelState;

extern const unsigned VR_VOLTAGE_MIN[NPZT];   /* params.beams[i].patches[j].voltage_min, per patch */
extern const unsigned VR_VOLTAGE_MAX[NPZT];

#endif
