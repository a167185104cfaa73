/* The almanac's apparent places of stars, in C.
 *
 * A line-for-line transcription of sains.almanac.apparent_directions_j with sains.almanac.deflect and
 * sains.almanac.aberrate: space motion with the Roemer term, parallax, light deflection by k bodies,
 * relativistic aberration, and the turn into the planet-fixed frame, star by star.  The Python sums
 * run in one order (_dot3: (a0 b0 + a1 b1) + a2 b2; _sum_columns: first to last), which this file
 * keeps; compiled with -ffp-contract=off, it gives the Python's bits (tests/test_native.py).  Used by
 * the camera's almanac (the truth's) and the filter's alike: each brings its own catalogue, rotation
 * and ephemeris states, and only the library is shared.
 */

#include <math.h>
#include <stddef.h>

#include "vec3.h"

/* the switches of apparent_directions_j (its keywords proper_motion, parallax, aberration, and a
 * mat to turn the directions by) */
enum { AP_PROPER_MOTION = 1, AP_PARALLAX = 2, AP_ABERRATION = 4, AP_TURN = 8 };
/* the star table (stars, per star) and the frame of an epoch and site (frame), in this order: the
 * observer's barycentric position and velocity, the rotation by rows, then per deflector its
 * barycentric position and velocity, its 2GM/c^2 and its limiting radius */
enum { SR_U0 = 0, SR_DIST = 3, SR_VEL = 4, SR_LAST = 7 };
enum { FM_POS = 0, FM_VEL = 3, FM_MAT = 6, FM_DEFL = 15, DF_POS = 0, DF_VEL = 3, DF_RS = 6, DF_BLIM = 7, DF_LAST = 8 };
enum { MAX_DEFLECTORS = 8 };

/* which = 0..3: a switch; 4, 5, 6, 7: the star table's row length, the frame's length before the
 * deflectors, a deflector's, and the most deflectors */
int sains_apparent_layout(int which)
{
    static const int v[] = {AP_PROPER_MOTION, AP_PARALLAX, AP_ABERRATION, AP_TURN, SR_LAST, FM_DEFL, DF_LAST,
                            MAX_DEFLECTORS};
    return which >= 0 && which < 8 ? v[which] : -1;
}

/* deflect() for one unit direction u (in place), the k deflectors of the frame */
static void deflect1(double u[3], const double *obs, int k, const double *defl, double c_mps)
{
    double w[MAX_DEFLECTORS], ep[MAX_DEFLECTORS], wem[MAX_DEFLECTORS], e[MAX_DEFLECTORS][3];
    for (int j = 0; j < k; j++) {
        const double *d = defl + DF_LAST * j;
        double g[3] = {d[DF_POS] - obs[0], d[DF_POS + 1] - obs[1], d[DF_POS + 2] - obs[2]};
        double dlt = np_maximum(dot3(u, g), 0.0) * (1.0 / c_mps);
        for (int i = 0; i < 3; i++)
            e[j][i] = dlt * d[DF_VEL + i] - g[i];
        double em = sqrt(dot3(e[j], e[j]));
        ep[j] = dot3(e[j], u) / em;
        double q = d[DF_BLIM] / em;
        w[j] = (d[DF_RS] / em) / np_maximum(1.0 + ep[j], 0.5 * (q * q));
        wem[j] = w[j] / em;
    }
    double s = w[0] * ep[0];
    for (int j = 1; j < k; j++)
        s = s + w[j] * ep[j];
    double f = 1.0 - s;
    for (int i = 0; i < 3; i++) {
        double acc = wem[0] * e[0][i];
        for (int j = 1; j < k; j++)
            acc = acc + wem[j] * e[j][i];
        u[i] = u[i] * f + acc;
    }
}

/* apparent_directions_j for n stars of the table (n x SR_LAST) seen in the frame, with k deflectors (0:
 * none) and the switches in flags; out (n x 3).  Returns 0, or -1 for k outside [0, MAX_DEFLECTORS]
 * (nothing written). */
int sains_apparent(int n, const double *stars, double dt_epoch_s, double c_mps, const double *frame, int k,
                   int flags, double *out)
{
    if (k > MAX_DEFLECTORS || k < 0)
        return -1;
    const double *pos_o = frame + FM_POS, *vel_o = frame + FM_VEL, *mat = frame + FM_MAT;
    double bm1 = 0.0, b[3] = {0.0, 0.0, 0.0};
    if (flags & AP_ABERRATION) {
        for (int i = 0; i < 3; i++)
            b[i] = vel_o[i] / c_mps;
        bm1 = sqrt(1.0 - ((b[0] * b[0] + b[1] * b[1]) + b[2] * b[2]));
    }
    for (int s = 0; s < n; s++) {
        const double *a = stars + SR_LAST * s + SR_U0, *v = stars + SR_LAST * s + SR_VEL;
        const double dist = stars[SR_LAST * s + SR_DIST];
        double p[3], u[3];
        for (int i = 0; i < 3; i++)
            p[i] = a[i] * dist;
        if (flags & AP_PROPER_MOTION) {
            double dt = dt_epoch_s + dot3(a, pos_o) / c_mps;
            for (int i = 0; i < 3; i++)
                p[i] = p[i] + v[i] * dt;
        }
        if (flags & AP_PARALLAX)
            for (int i = 0; i < 3; i++)
                p[i] = p[i] - pos_o[i];
        double r = sqrt(dot3(p, p));
        for (int i = 0; i < 3; i++)
            u[i] = p[i] / r;
        if (k > 0)
            deflect1(u, pos_o, k, frame + FM_DEFL, c_mps);
        if (flags & AP_ABERRATION) {
            double f = 1.0 + dot3(u, b) / (1.0 + bm1);
            for (int i = 0; i < 3; i++)
                u[i] = bm1 * u[i] + f * b[i];
        }
        double m = sqrt(dot3(u, u));
        for (int i = 0; i < 3; i++)
            u[i] = u[i] / m;
        double *o = out + 3 * s;
        if (flags & AP_TURN)
            rows3(mat, u, o);
        else
            for (int i = 0; i < 3; i++)
                o[i] = u[i];
    }
    return 0;
}
