/* The spherical-harmonic gravitation of a low-degree field at one point, in C.
 *
 * A line-for-line transcription of the Python reference sains.gravity._sh_scalar_py (the u^m-factored
 * recursion in scalars), every operation in its order, compiled with -ffp-contract=off: the same bits
 * (tests/test_native.py).  sains_sh_scalar takes the spherical coordinates from the caller
 * (sains.gravity._sph); sains_gravity_samples forms them itself, with the same sums, for the filter's
 * seven gravity samples of a covariance interval (sains.ekf.gravity_samples with
 * _total_gravity_floats, GravityModel._enu_floats and GravityModel._sh_m).
 *
 * tab: for n = 0..N, m = 0..n, the six numbers (C, S, a, b, alpha/2, beta/2) of the reference's rows,
 * then sect[0..N], then gamma[0..N] (sains.gravity._Rows.flat).
 */

#include <math.h>
#include <stddef.h>

#include "vec3.h"

#define SH_MAX 14 /* sains.gravity._SCALAR_MAX_DEGREE */

int sains_sh_max_degree(void) { return SH_MAX; }

int sains_sh_scalar(const double *tab, int N, double gm, double r_ref, double r, double t, double u,
                    double cl, double sl, double *out)
{
    if (N < 0 || N > SH_MAX)
        return -1;
    double cu[SH_MAX + 1], su[SH_MAX + 1], ct[SH_MAX + 1], st[SH_MAX + 1], ce[SH_MAX + 1], se[SH_MAX + 1];
    double q = r_ref / r;
    double u2 = u * u;
    for (int m = 0; m <= N; m++) {
        cu[m] = 1.0;
        su[m] = 0.0;
        ct[m] = u;
        st[m] = 0.0;
        ce[m] = 0.0;
        se[m] = 0.0;
    }
    double cmv = 1.0, smv = 0.0, upow = 1.0;
    for (int m = 1; m <= N; m++) {
        ct[m] = upow * (cmv * cl - smv * sl);
        st[m] = upow * (smv * cl + cmv * sl);
        double c2 = cmv * cl - smv * sl, s2 = smv * cl + cmv * sl;
        cmv = c2;
        smv = s2;
        ce[m] = (double)m * upow * cmv;
        se[m] = (double)m * upow * smv;
        upow *= u;
        cu[m] = upow * cmv;
        su[m] = upow * smv;
    }
    ct[0] = u;
    const double *sect = tab + 6 * (N + 1) * (N + 2) / 2;
    const double *gam = sect + (N + 1);
    double bufs[3][SH_MAX + 2];
    double *p2 = bufs[0], *p1 = bufs[1], *row = bufs[2];
    p1[0] = 1.0;
    double c00 = tab[0];
    double v_sum = c00, r_sum = c00, t_sum = 0.0, e_sum = 0.0;
    double qn = 1.0;
    for (int n = 1; n <= N; n++) {
        qn *= q;
        const double *rown = tab + 6 * n * (n + 1) / 2;
        for (int k = 0; k < n + 2; k++)
            row[k] = 0.0;
        for (int m = 0; m < n - 1; m++)
            row[m] = rown[6 * m + 2] * t * p1[m] - rown[6 * m + 3] * p2[m];
        row[n - 1] = rown[6 * (n - 1) + 2] * t * p1[n - 1];
        row[n] = sect[n];
        double cc = rown[0];
        double vn = cc * row[0];
        double tn = cc * (-gam[n] * row[1]) * u;
        double en = 0.0;
        for (int m = 1; m <= n; m++) {
            const double *c = rown + 6 * m;
            double ss = c[1], ha = c[4], hb = c[5];
            cc = c[0];
            double p = row[m];
            double d = ha * row[m - 1] - hb * u2 * row[m + 1];
            vn += (cc * cu[m] + ss * su[m]) * p;
            tn += (cc * ct[m] + ss * st[m]) * d;
            en += (ss * ce[m] - cc * se[m]) * p;
        }
        v_sum += qn * vn;
        r_sum += (double)(n + 1) * qn * vn;
        t_sum += qn * tn;
        e_sum += qn * en;
        double *old = p2; /* p2, p1 = p1, row */
        p2 = p1;
        p1 = row;
        row = old;
    }
    double gm_r2 = gm / (r * r);
    double g_r = -gm_r2 * r_sum;
    double g_t = gm_r2 * t_sum;
    double g_l = gm_r2 * e_sum;
    double h = g_r * u + g_t * t;
    out[0] = gm / r * v_sum;
    out[1] = h * cl - g_l * sl;
    out[2] = h * sl + g_l * cl;
    out[3] = g_r * t - g_t * u;
    return 0;
}

/* sains.gravity._sph */
static void sph(double x, double y, double z, double *r, double *t, double *u, double *cl, double *sl)
{
    double rho = sqrt(x * x + y * y);
    *r = sqrt(rho * rho + z * z);
    *t = z / *r;
    *u = rho / *r;
    if (rho > 0.0) {
        *cl = x / rho;
        *sl = y / rho;
    } else {
        *cl = 1.0;
        *sl = 0.0;
    }
}

/* the constants of sains_gravity_samples (cst), in this order: the body's a, e2 and rotation rate, the
 * field's GM and reference radius, the three steps of the gradient (sains.ekf.GRADIENT_STEPS) */
enum { GS_A, GS_E2, GS_OMEGA, GS_GM, GS_RREF, GS_DLAT, GS_DLON, GS_DH, GS_LAST };

int sains_gravity_samples_size(void) { return GS_LAST; }

/* GravityModel._sh_m then _enu_floats(..., False) then sains.ekf._total_gravity_floats at one point */
static int total_gravity(const double *tab, int N, const double *cst, const double *fm, const double *mf,
                         double lat, double lon, double h, double *out)
{
    const double a = cst[GS_A], e2 = cst[GS_E2];
    double sl = sin(lat), cl = cos(lat), so = sin(lon), co = cos(lon);
    double r_p = a / sqrt(1.0 - e2 * sl * sl);
    double p[3] = {(r_p + h) * cl * co, (r_p + h) * cl * so, (r_p * (1.0 - e2) + h) * sl}, pf[3];
    if (fm != NULL) /* m -> the field's frame (GravityModel._sh_m) */
        rows3(fm, p, pf);
    else
        pf[0] = p[0], pf[1] = p[1], pf[2] = p[2];
    double r, t, u, c, s, g[4];
    sph(pf[0], pf[1], pf[2], &r, &t, &u, &c, &s);
    if (sains_sh_scalar(tab, N, cst[GS_GM], cst[GS_RREF], r, t, u, c, s, g) != 0)
        return -1;
    double gm[3] = {g[1], g[2], g[3]};
    if (mf != NULL) /* the field's frame -> m */
        rows3(mf, g + 1, gm);
    const double gx = gm[0], gy = gm[1], gz = gm[2];
    double ge = -so * gx + co * gy;
    double gn = -sl * co * gx - sl * so * gy + cl * gz;
    double gu = cl * co * gx + cl * so * gy + sl * gz;
    /* the centrifugal term of _total_gravity_floats, written out as there */
    double om = cst[GS_OMEGA];
    double sn = sin(lat), cs = cos(lat);
    double w1 = om * cs, w2 = om * sn;
    double w = sqrt(1.0 - e2 * sn * sn);
    double r1 = -a * e2 * cs * sn / w, r2 = a * w + h;
    double x0 = w1 * r2 - w2 * r1;
    double xx1 = w2 * 0.0 - 0.0 * r2;
    double xx2 = 0.0 * r1 - w1 * 0.0;
    out[0] = ge + -(w1 * xx2 - w2 * xx1);
    out[1] = gn + -(w2 * x0 - 0.0 * xx2);
    out[2] = gu + -(0.0 * xx1 - w1 * x0);
    return 0;
}

/* sains.ekf.gravity_samples: the filter's gravity at latitude +- dlat, longitude +- dlon, height +- dh and
 * the point itself (out: 21), for a field of degree N <= SH_MAX (tab as sains_sh_scalar's); fm and mf the
 * field's rotations by rows (NULL: none).  Returns 0, or -1 for N out of range (nothing written). */
int sains_gravity_samples(const double *tab, int N, const double *cst, const double *fm, const double *mf,
                          double lat, double lon, double h, double *out)
{
    if (N < 0 || N > SH_MAX)
        return -1;
    const double dla = cst[GS_DLAT], dlo = cst[GS_DLON], dh = cst[GS_DH];
    const double pts[7][3] = {{lat + dla, lon, h}, {lat - dla, lon, h}, {lat, lon + dlo, h}, {lat, lon - dlo, h},
                              {lat, lon, h + dh}, {lat, lon, h - dh}, {lat, lon, h}};
    for (int k = 0; k < 7; k++)
        total_gravity(tab, N, cst, fm, mf, pts[k][0], pts[k][1], pts[k][2], out + 3 * k);
    return 0;
}
