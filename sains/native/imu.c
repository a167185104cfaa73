/* The simulated IMU's increments of a communication step, in C.
 *
 * A line-for-line transcription of the arithmetic of sains.blocks.imu.Imu.step and Imu._noise_sums
 * for the sub-intervals of a step: each sub-interval's sums of its samples' unit normals (drawn in
 * Python from the IMU's generator, the accelerometer's then the gyro's for one sub-interval after the
 * other), its span, and its increments (I + Y + X)((f + b) span + sums sigma) with the arithmetic of
 * sains.geodesy.mat3_rows; then the step's totals.  Elementwise numpy in the same order, so no sum is
 * reordered: the Python's bits (tests/test_native.py).  This is the truth's model, not the filter's.
 */

#include "vec3.h"

/* the IMU's constant errors (prm), in this order: the accelerometer's bias, the gyro's bias, the
 * accelerometer's and the gyro's error matrices by rows */
enum { IP_BA = 0, IP_BG = 3, IP_MA = 6, IP_MG = 15, IP_LAST = 24 };

int sains_imu_param_size(void) { return IP_LAST; }

/* n_sub sub-intervals with counts[j] samples each (z: 2 sum(counts) x 3 normals, f_sub and w_sub:
 * n_sub x 3 true specific force and rate), sample interval ts and noise scales noise_a, noise_g: dv,
 * dth (n_slots x 3) and dt (n_slots) written whole (zero where a sub-interval has no sample and beyond
 * n_sub), totals = the sums of dv and dth over the n_sub sub-intervals, first to last (6). */
void sains_imu_increments(int n_sub, int n_slots, const long long *counts, const double *z, const double *f_sub,
                          const double *w_sub, const double *prm, double ts, double noise_a, double noise_g,
                          double *dv, double *dth, double *dt, double *totals)
{
    long long k = 0;
    for (int j = 0; j < n_slots; j++) {
        for (int i = 0; i < 3; i++) {
            dv[3 * j + i] = 0.0;
            dth[3 * j + i] = 0.0;
        }
        dt[j] = 0.0;
    }
    for (int j = 0; j < n_sub; j++) {
        const long long n = counts[j];
        if (n <= 0)
            continue;
        double sa[3], sg[3], xa[3], xg[3];
        const double *za = z + 3 * k, *zg = z + 3 * (k + n);
        for (int i = 0; i < 3; i++) {
            sa[i] = za[i];
            sg[i] = zg[i];
        }
        for (long long s = 1; s < n; s++)
            for (int i = 0; i < 3; i++) {
                sa[i] = sa[i] + za[3 * s + i];
                sg[i] = sg[i] + zg[3 * s + i];
            }
        k += 2 * n;
        const double span = (double)n * ts;
        for (int i = 0; i < 3; i++) {
            xa[i] = (f_sub[3 * j + i] + prm[IP_BA + i]) * span + sa[i] * noise_a;
            xg[i] = (w_sub[3 * j + i] + prm[IP_BG + i]) * span + sg[i] * noise_g;
        }
        rows3(prm + IP_MA, xa, dv + 3 * j);
        rows3(prm + IP_MG, xg, dth + 3 * j);
        dt[j] = span;
    }
    for (int i = 0; i < 3; i++) {
        double a = dv[i], g = dth[i];
        for (int j = 1; j < n_sub; j++) {
            a = a + dv[3 * j + i];
            g = g + dth[3 * j + i];
        }
        totals[i] = a;
        totals[3 + i] = g;
    }
}
