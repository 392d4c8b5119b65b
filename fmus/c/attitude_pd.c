/* The attitude PD of controllers/pd.py (attitude_pd.h). */
#include "attitude_pd.h"

double flexsat_clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

void attitude_pd(const double q[4], const double w[3], double kp, double kd, double tau_max, double torque[3]) {
    const double sign = q[0] < 0.0 ? -1.0 : 1.0;
    int k;
    for (k = 0; k < 3; k++) torque[k] = flexsat_clip(-kp * 2.0 * sign * q[k + 1] - kd * w[k], -tau_max, tau_max);
}
