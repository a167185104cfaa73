/* Barycentric states of several targets from the Chebyshev segments of a JPL SPK type-2 kernel, in C.
 *
 * A transcription of the Python reference sains.ephemeris._ChebSegment.state (each segment) and
 * Ephemeris.states (the chains' sums), every operation in its order, compiled with -ffp-contract=off:
 * the same bits (tests/test_native.py).  The record is found with the arithmetic of Python's float
 * divmod (CPython's float_divmod), the sums over the coefficients run from the first to the last,
 * each chain's states are added to zeros in the chain's order and the sums turned into metres last.
 *
 * seg: per segment (init_s, intlen_s, n_records, n_coef, record_stride); coef: per segment the address of
 * its coefficients (km), record r's 3 x n_coef doubles at coef + r * record_stride (the kernel's own
 * layout, read in place: 3 n_coef plus the record's midpoint and radius).  chain: per target the number of its segments,
 * then their indices.  pos, vel: n_targets x 3 (m, m/s).  Returns 0, or -1 (a time outside a
 * segment's records, too many coefficients): nothing written, the caller takes the Python path.
 */

#include <math.h>

#define CHEB_MAX 64 /* the most coefficients per component (DE421 has 7 to 13) */

int sains_cheb_max(void) { return CHEB_MAX; }

/* Python's divmod(vx, wx) of floats: floor division and modulo */
static void py_divmod(double vx, double wx, double *floordiv, double *mod)
{
    double m = fmod(vx, wx);
    double div = (vx - m) / wx;
    if (m != 0.0) {
        if ((wx < 0.0) != (m < 0.0)) {
            m += wx;
            div -= 1.0;
        }
    } else {
        m = copysign(0.0, wx);
    }
    double fd;
    if (div != 0.0) {
        fd = floor(div);
        if (div - fd > 0.5)
            fd += 1.0;
    } else {
        fd = copysign(0.0, vx / wx);
    }
    *floordiv = fd;
    *mod = m;
}

/* one segment: position (km) and velocity (km/s), _ChebSegment.state */
static int cheb_state(const double *sg, const double *coef, double t, double *p, double *v)
{
    double init = sg[0], intlen = sg[1];
    long n_records = (long)sg[2];
    int n = (int)sg[3];
    long stride = (long)sg[4];
    if (n < 2 || n > CHEB_MAX)
        return -1;
    double fi, offset;
    py_divmod(t - init, intlen, &fi, &offset);
    if (!(fi >= 0.0 && fi <= (double)n_records))
        return -1;
    long index = (long)fi;
    if (index == n_records) { /* the very end of the span, as jplephem */
        index -= 1;
        offset += intlen;
    }
    double s = 2.0 * offset / intlen - 1.0;
    double two_s = 2.0 * s;
    double T[CHEB_MAX], D[CHEB_MAX];
    double t0 = 1.0, t1 = s, d0 = 0.0, d1 = 1.0;
    T[0] = t0;
    D[0] = d0;
    T[1] = t1;
    D[1] = d1;
    for (int k = 2; k < n; k++) {
        double t_new = two_s * t1 - t0;
        double d_new = 2.0 * t1 + two_s * d1 - d0;
        t0 = t1;
        t1 = t_new;
        d0 = d1;
        d1 = d_new;
        T[k] = t1;
        D[k] = d1;
    }
    const double *c = coef + index * stride;
    double scale = 2.0 / intlen;
    for (int i = 0; i < 3; i++) {
        const double *ci = c + i * n;
        double pos = ci[0] * T[0], der = ci[0] * D[0];
        for (int k = 1; k < n; k++) {
            pos += ci[k] * T[k];
            der += ci[k] * D[k];
        }
        p[i] = pos;
        v[i] = der * scale;
    }
    return 0;
}

int sains_ephemeris(int n_targets, const int *chain, const double *seg, const double *const *coef, double t,
                    double km, double *pos, double *vel)
{
    double ps[3 * 16], vs[3 * 16];
    if (n_targets > 16)
        return -1;
    const int *c = chain;
    for (int i = 0; i < n_targets; i++) {
        double *p = ps + 3 * i, *v = vs + 3 * i;
        p[0] = p[1] = p[2] = v[0] = v[1] = v[2] = 0.0;
        int k = *c++;
        for (int j = 0; j < k; j++) {
            int s = *c++;
            double sp[3], sv[3];
            if (cheb_state(seg + 5 * s, coef[s], t, sp, sv))
                return -1;
            for (int a = 0; a < 3; a++) {
                p[a] += sp[a];
                v[a] += sv[a];
            }
        }
    }
    for (int i = 0; i < 3 * n_targets; i++) {
        pos[i] = ps[i] * km;
        vel[i] = vs[i] * km;
    }
    return 0;
}
