/* The filter's strapdown mechanization over the IMU intervals of a communication step, in C.
 *
 * A line-for-line transcription of the Python reference: the corrections of the increments
 * (sains.ekf.SainsEkf.correct_increments, eqs. 3 and 6), sains.ins.Mechanization.step (without the
 * motion corrections), sains.ins._GravityCache.components (without the horizontal gradient) and the
 * bookkeeping of sains.ekf.SainsEkf._propagate_corrected for a case at rest (not turning).  Every
 * operation is the reference's, in its order, in IEEE double precision, and the library is compiled
 * with -ffp-contract=off (no fused multiply-adds), so the results are the reference's bit for bit:
 * tests/test_native.py checks that, interval by interval and over whole runs.  sin, cos, sqrt and
 * pow are the C library's, which CPython's math module and float ** call too.
 *
 * The kernel stops where the reference does something it does not: before an interval that turns
 * the case, before an interval that leaves the gravity cache's sphere, and after an interval that
 * completes a covariance interval (the caller then propagates the covariance and calls again).
 *
 * Loaded with ctypes (sains/native/__init__.py): no Python headers, no Python API.
 */
#include <math.h>

#include "quaternion.h"

#define SAINS_NATIVE_VERSION 8

/* the navigation state and the accumulators (st), in this order */
enum { ST_LAT, ST_LON, ST_H, ST_VE, ST_VN, ST_VU, ST_QX, ST_QY, ST_QZ, ST_QW, ST_T_NAV, ST_ACC_DT,
       ST_ACC_DV, ST_ACC_DTH = ST_ACC_DV + 3, ST_OMEGA = ST_ACC_DTH + 3, ST_LAST = ST_OMEGA + 3 };

/* the constants of a call (prm), in this order */
enum { P_A, P_E2, P_OMEGA, P_LAT0, P_LON0, P_H0, P_RM0, P_RP0, P_COS0, P_G0E, P_G0N, P_G0U, P_GRAD_UP,
       P_MOVE, P_XI, P_ETA, P_DGU, P_TURN_RATE, P_COV_DUE, P_LAST };

/* why the kernel returned */
enum { DONE = 0, COVARIANCE_DUE = 1, TURNING = 2, GRAVITY_MOVE = 3 };

int sains_native_version(void) { return SAINS_NATIVE_VERSION; }

/* whether this CPU (and its OS) runs AVX2: the loader asks the baseline library before it loads the one
 * built with -mavx2 (_kernels_avx2), whose own code this CPU might not run */
int sains_cpu_avx2(void)
{
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? 1 : 0;
#else
    return 0;
#endif
}
int sains_native_state_size(void) { return ST_LAST; }
int sains_native_param_size(void) { return P_LAST; }

static void rv2q(double x, double y, double z, double q[4])
{
    double a2 = x * x + y * y + z * z, s, c;
    if (a2 < 1e-16) {
        s = 0.5 - a2 / 48.0;
        c = 1.0 - a2 / 8.0;
    } else {
        double a = sqrt(a2);
        s = sin(0.5 * a) / a;
        c = cos(0.5 * a);
    }
    q[0] = x * s;
    q[1] = y * s;
    q[2] = z * s;
    q[3] = c;
}

static void qrot(const double q[4], const double v[3], double out[3])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    double vx = v[0], vy = v[1], vz = v[2];
    double tx = 2.0 * (y * vz - z * vy);
    double ty = 2.0 * (z * vx - x * vz);
    double tz = 2.0 * (x * vy - y * vx);
    out[0] = vx + w * tx + (y * tz - z * ty);
    out[1] = vy + w * ty + (z * tx - x * tz);
    out[2] = vz + w * tz + (x * ty - y * tx);
}

/* sains.ekf.SainsEkf._corrections: I - Y(nu) - diag(x), elementwise as numpy forms it, with
 * Y(nu) = [[0, xz, -xy], [-yz, 0, yx], [zy, -zx, 0]] for nu = (xy, xz, yx, yz, zx, zy)
 * (sains.instruments.nonorthogonality_matrix) */
static void correction(const double *nu, const double *x, double m[9])
{
    const double y[9] = {0.0, nu[1], -nu[0], -nu[3], 0.0, nu[2], nu[5], -nu[4], 0.0};
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            m[3 * i + k] = ((i == k ? 1.0 : 0.0) - y[3 * i + k]) - (i == k ? x[i] : 0.0);
}

/* Runs intervals j = 0 .. n-1 (rows of the n x 3 measured increments; dt n) from st, updating st in
 * place.  sens: the instrument estimates, with the accelerometers' bias, scale factors and
 * nonorthogonalities and the gyros' at the offsets off[0..5] (ba, xa, na, bg, xg, ng).  Returns the
 * number of intervals done; *why says why it stopped. */
int sains_mechanize(double *st, const double *prm, const double *sens, const int *off, const double *dv_meas,
                    const double *dth_meas, const double *dt_s, int n, int *why)
{
    const double a = prm[P_A], e2 = prm[P_E2], om = prm[P_OMEGA];
    const double *ba = sens + off[0], *bg = sens + off[3];
    double ma[9], mg[9];
    correction(sens + off[2], sens + off[1], ma);
    correction(sens + off[5], sens + off[4], mg);
    *why = DONE;
    for (int j = 0; j < n; j++) {
        const double dt = dt_s[j];
        const double *x = dv_meas + 3 * j, *w = dth_meas + 3 * j;
        /* correct_increments: (I - Y - Xi) d - b dt, as sains.geodesy.mat3_rows sums it */
        double dvc[3], dthc[3];
        for (int k = 0; k < 3; k++) {
            dvc[k] = ((ma[3 * k] * x[0] + ma[3 * k + 1] * x[1]) + ma[3 * k + 2] * x[2]) - ba[k] * dt;
            dthc[k] = ((mg[3 * k] * w[0] + mg[3 * k + 1] * w[1]) + mg[3 * k + 2] * w[2]) - bg[k] * dt;
        }
        /* _propagate_corrected: the turning test */
        if (dthc[0] * dthc[0] + dthc[1] * dthc[1] + dthc[2] * dthc[2] > pow(prm[P_TURN_RATE] * dt, 2.0)) {
            *why = TURNING;
            return j;
        }
        /* Mechanization.step */
        double lat = st[ST_LAT], lon = st[ST_LON], h = st[ST_H];
        double ve = st[ST_VE], vn = st[ST_VN], vu = st[ST_VU];
        double sl = sin(lat), cl = cos(lat);
        double w2 = 1.0 - e2 * sl * sl;
        double wr = sqrt(w2);
        double r_p = a / wr;
        double r_m = a * (1.0 - e2) / (w2 * wr);
        double RM = r_m + h, RN = r_p + h;
        double wim0 = 0.0, wim1 = om * cl, wim2 = om * sl;
        double wml0 = -vn / RM, wml1 = ve / RN, wml2 = ve * sl / cl / RN;
        double wil0 = wim0 + wml0, wil1 = wim1 + wml1, wil2 = wim2 + wml2;
        double q0[4] = {st[ST_QX], st[ST_QY], st[ST_QZ], st[ST_QW]};
        double qb[4], qn[4], t4[4], qm[4], q1[4];
        rv2q(0.5 * dthc[0], 0.5 * dthc[1], 0.5 * dthc[2], qb);
        rv2q(-0.5 * wil0 * dt, -0.5 * wil1 * dt, -0.5 * wil2 * dt, qn);
        qmul(q0, qb, t4);
        qmul(qn, t4, qm);
        qmul(qm, qb, t4);
        qmul(qn, t4, q1);
        double nq = sqrt(pow(q1[0], 2.0) + pow(q1[1], 2.0) + pow(q1[2], 2.0) + pow(q1[3], 2.0));
        double sgn = q1[3] >= 0.0 ? 1.0 / nq : -1.0 / nq;
        double dv[3];
        qrot(qm, dvc, dv);
        /* _GravityCache.components: inside the cache's sphere, else the caller refreshes it */
        double dn = (lat - prm[P_LAT0]) * prm[P_RM0];
        double de = (lon - prm[P_LON0]) * prm[P_RP0] * prm[P_COS0];
        if (!(dn * dn + de * de + pow(h - prm[P_H0], 2.0) < pow(prm[P_MOVE], 2.0))) {
            *why = GRAVITY_MOVE;
            return j;
        }
        double g0 = prm[P_G0E], g1 = prm[P_G0N], g2 = prm[P_G0U] + prm[P_GRAD_UP] * (h - prm[P_H0]);
        double xi = prm[P_XI], eta = prm[P_ETA], dgu = prm[P_DGU];
        if (xi != 0.0 || eta != 0.0 || dgu != 0.0) {  /* Python's truth of a float: NaN is true */
            double n0 = g0 + g2 * eta, n1 = g1 + g2 * xi, n2 = g2 + dgu;
            g0 = n0;
            g1 = n1;
            g2 = n2;
        }
        double rn = -a * e2 * cl * sl / wr;
        double ru = a * wr + h;
        double c0 = wim1 * ru - wim2 * rn;
        double cen0 = 0.0, cen1 = -wim2 * c0, cen2 = wim1 * c0;
        double a0 = wml0 + 2.0 * wim0, a1 = wml1 + 2.0 * wim1, a2 = wml2 + 2.0 * wim2;
        double cor0 = a1 * vu - a2 * vn, cor1 = a2 * ve - a0 * vu, cor2 = a0 * vn - a1 * ve;
        double v1e = ve + dv[0] + (g0 + cen0 - cor0) * dt;
        double v1n = vn + dv[1] + (g1 + cen1 - cor1) * dt;
        double v1u = vu + dv[2] + (g2 + cen2 - cor2) * dt;
        double me = 0.5 * (ve + v1e), mn = 0.5 * (vn + v1n), mu = 0.5 * (vu + v1u);
        double lat_mid = lat + 0.5 * mn / RM * dt;
        double h_mid = h + 0.5 * mu * dt;
        double sm = sin(lat_mid), cm = cos(lat_mid);
        double w2m = 1.0 - e2 * sm * sm;
        double wrm = sqrt(w2m);
        double RMm = a * (1.0 - e2) / (w2m * wrm) + h_mid;
        double RNm = a / wrm + h_mid;
        st[ST_LAT] = lat + mn / RMm * dt;
        st[ST_LON] = lon + me / (RNm * cm) * dt;
        st[ST_H] = h + mu * dt;
        st[ST_VE] = v1e;
        st[ST_VN] = v1n;
        st[ST_VU] = v1u;
        st[ST_QX] = q1[0] * sgn;
        st[ST_QY] = q1[1] * sgn;
        st[ST_QZ] = q1[2] * sgn;
        st[ST_QW] = q1[3] * sgn;
        /* _propagate_corrected: the bookkeeping */
        if (dt > 0.0) {
            st[ST_OMEGA] = dthc[0] / dt;
            st[ST_OMEGA + 1] = dthc[1] / dt;
            st[ST_OMEGA + 2] = dthc[2] / dt;
        }
        st[ST_T_NAV] += dt;
        st[ST_ACC_DT] += dt;
        for (int k = 0; k < 3; k++) {
            st[ST_ACC_DV + k] += dv_meas[3 * j + k];
            st[ST_ACC_DTH + k] += dth_meas[3 * j + k];
        }
        if (st[ST_ACC_DT] >= prm[P_COV_DUE]) {
            *why = COVARIANCE_DUE;
            return j + 1;
        }
    }
    return n;
}
