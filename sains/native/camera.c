/* The star camera's measurements of a frame's stars, in C: the truth's model.
 *
 * A transcription of the Python reference sains.blocks.star_sensor.star_measurements, every operation
 * in its order, compiled with -ffp-contract=off: the same bits (tests/test_native.py).  Per star j,
 * from its true apparent direction s (planet-fixed, unit):
 *
 *   the almanac's error:  e1 = s x a / |s x a| (a the x axis, or the y axis where |s_x| >= 0.9),
 *                         e2 = s x e1, v = s + sig_alm (n0 e1 + n1 e2), v /= |v|   (sig_alm = 0: v = s);
 *   the case frame:       s_c = C_cm v;
 *   eq. (7) and noise:    y = M (s_c + b) + sig_j u,  sig_j = sqrt(sigma^2 + smear_j) where smear_j > 0.
 *
 * prm: C_cm by rows (9), b (3), M = I + Y + Xi by rows (9), sig_alm, sigma (CM_LAST = 23 numbers).
 * alm: n0, n1 of star j at alm[j * alm_stride] (unused when sig_alm is 0); noise: u of star j at
 * noise[j * noise_stride]; smear: n; out: n x 3.
 */

#include <math.h>

#include "vec3.h"

enum { CM_C = 0, CM_B = 9, CM_M = 12, CM_SIG_ALM = 21, CM_SIGMA = 22, CM_LAST = 23 };

int sains_camera_param_size(void) { return CM_LAST; }

void sains_star_measure(int n, const double *s_m, const double *alm, int alm_stride, const double *noise,
                        int noise_stride, const double *smear, const double *prm, double *out)
{
    double sig_alm = prm[CM_SIG_ALM], sigma = prm[CM_SIGMA];
    for (int j = 0; j < n; j++) {
        const double *s = s_m + 3 * j;
        double v[3] = {s[0], s[1], s[2]};
        if (sig_alm != 0.0) {
            const double *z = alm + (long)j * alm_stride;
            double a[3] = {0.0, 0.0, 0.0}, e1[3], e2[3];
            if (fabs(s[0]) >= 0.9)
                a[1] = 1.0;
            else
                a[0] = 1.0;
            cross3(s, a, e1);
            double m1 = sqrt(dot3(e1, e1));
            for (int k = 0; k < 3; k++)
                e1[k] = e1[k] / m1;
            cross3(s, e1, e2);
            for (int k = 0; k < 3; k++)
                v[k] = s[k] + sig_alm * (z[0] * e1[k] + z[1] * e2[k]);
            double mv = sqrt(dot3(v, v));
            for (int k = 0; k < 3; k++)
                v[k] = v[k] / mv;
        }
        double sc[3], y[3];
        rows3(prm + CM_C, v, sc);
        for (int k = 0; k < 3; k++)
            sc[k] = sc[k] + prm[CM_B + k];
        rows3(prm + CM_M, sc, y);
        double sig = smear[j] > 0.0 ? sqrt(sigma * sigma + smear[j]) : sigma;
        const double *u = noise + (long)j * noise_stride;
        for (int k = 0; k < 3; k++)
            out[3 * j + k] = y[k] + u[k] * sig;
    }
}
