/* The attitude PD of controllers/pd.py on the reaction wheels, shared by the PD and NARX C FMUs. */
#ifndef FLEXSAT_ATTITUDE_PD_H
#define FLEXSAT_ATTITUDE_PD_H

/* x limited to [lo, hi]. */
double flexsat_clip(double x, double lo, double hi);

/* tau_w = sat(-K_p,att 2 sign(q0) q_vec - K_d,att omega) [N m], limits +-tau_max, sign(0) = 1.
 * q: attitude quaternion (scalar first), w: body rate [rad/s]. */
void attitude_pd(const double q[4], const double w[3], double kp, double kd, double tau_max, double torque[3]);

#endif
