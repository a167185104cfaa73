/* The simulated vehicle's true specific force and rate of a case at rest, in C.
 *
 * A line-for-line transcription of sains.blocks.vehicle.Vehicle._sense_static for the IAU rotation
 * with the step's sub-intervals inside one second (the usual case): the planet's rate interpolated
 * between its 1 s nodes, resolved in the level frame, the centripetal term, and both turned into the
 * case frame, with the arithmetic of sains.geodesy.mat3_rows and cross_rows (elementwise numpy, in
 * the same order).  This is the truth's model, not the filter's; the two only share the library.
 * Compiled with -ffp-contract=off: the Python's bits (tests/test_native.py).
 */

#include "vec3.h"

/* the constant frames (frames), in this order: mat_lm (9, rows), r_l (3), the gravitation (3),
 * mat_lc^T (9, rows), the case's rate against the level frame (3) */
enum { FR_LM = 0, FR_R = 9, FR_G = 12, FR_CL = 15, FR_WLC = 24, FR_LAST = 27 };

int sains_sensing_size(void) { return FR_LAST; }

/* n times t_s (s since the epoch) in the second [k, k + 1): the planet's rate w_m = w0 + (t - k) (w1 - w0)
 * and then f (n x 3) and w (n x 3) in the case frame. */
void sains_sense_static(int n, const double *t_s, double k, const double *w0, const double *w1,
                        const double *frames, double *f_out, double *w_out)
{
    const double *m_lm = frames + FR_LM, *r = frames + FR_R, *g = frames + FR_G;
    const double *c_cl = frames + FR_CL, *w_lc = frames + FR_WLC;
    const double dw[3] = {w1[0] - w0[0], w1[1] - w0[1], w1[2] - w0[2]};
    for (int j = 0; j < n; j++) {
        double dt = t_s[j] - k, w_m[3], w_il[3], t1[3], t2[3], a[3], wc[3];
        for (int i = 0; i < 3; i++)
            w_m[i] = w0[i] + dt * dw[i];
        rows3(m_lm, w_m, w_il);
        cross3(w_il, r, t1);
        cross3(w_il, t1, t2);
        for (int i = 0; i < 3; i++)
            a[i] = -g[i] - -t2[i]; /* -g - cen, cen = -(w x (w x r)) */
        rows3(c_cl, a, f_out + 3 * j);
        rows3(c_cl, w_il, wc);
        for (int i = 0; i < 3; i++)
            w_out[3 * j + i] = wc[i] + w_lc[i];
    }
}
