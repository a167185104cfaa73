/* The spherical-harmonic gravitation of a low-degree field at one point, in C.
 *
 * A line-for-line transcription of the Python reference sains.gravity._sh_scalar_py (the u^m-factored
 * recursion in scalars), every operation in its order, compiled with -ffp-contract=off: the same bits
 * (tests/test_native.py).  The spherical coordinates come from the caller (sains.gravity._sph, whose
 * math.hypot is CPython's own algorithm, not the C library's).
 *
 * tab: for n = 0..N, m = 0..n, the six numbers (C, S, a, b, alpha/2, beta/2) of the reference's rows,
 * then sect[0..N], then gamma[0..N] (sains.gravity._Rows.flat).
 */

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
