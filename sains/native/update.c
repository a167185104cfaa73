/* The filter's measurement update of at most three rows, with its injection and reset, in C.
 *
 * A line-for-line transcription of the Python reference in sains/ekf.py: small_update (the gated
 * Schmidt-Kalman update in Joseph form), _inject (the estimate moved by the correction) and
 * _reset_rows with _apply_reset (the covariance re-expressed about the moved estimate), with
 * _small_inverse, _lm_rows, _psi_times, _mat3_vec, _left_jacobian, _level_turn and the quaternion
 * functions of sains/attitude.py that they call.  Every sum is the reference's, in its order, and
 * the library is compiled with -ffp-contract=off, so the results are the reference's bit for bit
 * (tests/test_native.py).  sin, cos, atan2 and sqrt are the C library's, which CPython's math module
 * calls too.
 */
#include <math.h>

#include "quaternion.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846 /* the double nearest pi, as math.pi */
#endif

#define N_ERR 53
#define N_SENS (N_ERR - 9)
#define SMALL_M 3

int sains_update_size(void) { return N_ERR; }
int sains_update_max_rows(void) { return SMALL_M; }

/* sains.attitude.quat_normalize (in place) */
static void u_qnormalize(double q[4])
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int i = 0; i < 4; i++)
        q[i] = q[i] / n;
    if (!(q[3] >= 0.0))
        for (int i = 0; i < 4; i++)
            q[i] = -q[i];
}

/* sains.attitude.rotvec_to_quat */
static void u_rv2q(const double v[3], double q[4])
{
    double ang = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), s, c;
    if (ang < 1e-8) {
        s = 0.5 - ang * ang / 48.0;
        c = 1.0 - ang * ang / 8.0;
    } else {
        s = sin(0.5 * ang) / ang;
        c = cos(0.5 * ang);
    }
    q[0] = v[0] * s;
    q[1] = v[1] * s;
    q[2] = v[2] * s;
    q[3] = c;
}

/* sains.attitude.quat_to_rotvec */
static void u_q2rv(const double q_in[4], double v[3])
{
    double q[4] = {q_in[0], q_in[1], q_in[2], q_in[3]};
    u_qnormalize(q);
    double s = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    if (s < 1e-12) {
        for (int i = 0; i < 3; i++)
            v[i] = 2.0 * q[i];
        return;
    }
    double f = 2.0 * atan2(s, q[3]) / s;
    for (int i = 0; i < 3; i++)
        v[i] = q[i] * f;
}

/* sains.ekf._lm_rows: mat_lm as rows */
static void u_lm(double lat, double lon, double c[3][3])
{
    double sl = sin(lat), cl = cos(lat), so = sin(lon), co = cos(lon);
    c[0][0] = -so;       c[0][1] = co;        c[0][2] = 0.0;
    c[1][0] = -sl * co;  c[1][1] = -sl * so;  c[1][2] = cl;
    c[2][0] = cl * co;   c[2][1] = cl * so;   c[2][2] = sl;
}

/* sains.ekf._level_turn */
static void u_level_turn(double lat0, double lon0, double lat1, double lon1, double rho[3])
{
    double s1 = sin(0.25 * M_PI - 0.5 * lat1), c1 = cos(0.25 * M_PI - 0.5 * lat1);
    double sz = sin(0.5 * (lon1 - lon0)), cz = cos(0.5 * (lon1 - lon0));
    double s0 = sin(0.5 * lat0 - 0.25 * M_PI), c0 = cos(0.5 * lat0 - 0.25 * M_PI);
    const double qa[4] = {-s1, 0.0, 0.0, c1}, qb[4] = {0.0, 0.0, -sz, cz}, qc[4] = {-s0, 0.0, 0.0, c0};
    double t[4], q[4];
    qmul(qb, qc, t);
    qmul(qa, t, q);
    if (!(q[3] >= 0.0))
        for (int i = 0; i < 4; i++)
            q[i] = -q[i];
    u_q2rv(q, rho);
}

/* sains.ekf._left_jacobian */
static void u_left_jacobian(double x, double y, double z, double j[3][3])
{
    double t2 = x * x + y * y + z * z, th = sqrt(t2), a, b;
    if (th < 1e-6) {
        a = 0.5;
        b = 1.0 / 6.0;
    } else {
        a = (1.0 - cos(th)) / t2;
        b = (th - sin(th)) / (t2 * th);
    }
    j[0][0] = 1.0 + b * (x * x - t2); j[0][1] = -a * z + b * x * y;    j[0][2] = a * y + b * x * z;
    j[1][0] = a * z + b * x * y;      j[1][1] = 1.0 + b * (y * y - t2); j[1][2] = -a * x + b * y * z;
    j[2][0] = -a * y + b * x * z;     j[2][1] = a * x + b * y * z;     j[2][2] = 1.0 + b * (z * z - t2);
}

/* sains.ekf._inject: nav = (lat, lon, h, v[3], q[4]) and sens moved by d, in place */
static void u_inject(double *nav, double *sens, const double *d)
{
    double lat0 = nav[0], lon0 = nav[1], q[4], r[4], t[4];
    double lat1 = lat0 + d[0], lon1 = lon0 + d[1];
    const double *q_lc = nav + 6;
    if (d[0] == 0.0 && d[1] == 0.0) {
        u_rv2q(d + 6, r);
        qmul(r, q_lc, q);
    } else {
        double c[3][3], phi[3], rho[3];
        double p0 = sin(lon0) * d[0], p1 = -cos(lon0) * d[0], p2 = d[1];
        u_lm(lat0, lon0, c);
        for (int i = 0; i < 3; i++)
            phi[i] = d[6 + i] + (c[i][0] * p0 + c[i][1] * p1 + c[i][2] * p2);
        u_level_turn(lat0, lon0, lat1, lon1, rho);
        u_rv2q(phi, r);
        qmul(r, q_lc, t);
        u_rv2q(rho, r);
        qmul(r, t, q);
    }
    u_qnormalize(q);
    nav[0] = lat1;
    nav[1] = lon1;
    nav[2] = nav[2] + d[2];
    for (int i = 0; i < 3; i++)
        nav[3 + i] = nav[3 + i] + d[3 + i];
    for (int i = 0; i < 4; i++)
        nav[6 + i] = q[i];
    for (int i = 0; i < N_SENS; i++)
        sens[i] = sens[i] + d[9 + i];
}

/* sains.ekf._reset_rows: the columns (0, 1, 6, 7, 8) of rows 6-8 of the reset Jacobian */
static void u_reset_rows(double lat0, double lon0, double lat1, double lon1, const double *d, double rows[3][5])
{
    double c0[3][3], c1[3][3], jl[3][3], t[3], b[3][2];
    u_lm(lat0, lon0, c0);
    u_lm(lat1, lon1, c1);
    for (int i = 0; i < 3; i++)
        t[i] = c0[0][i] * d[6] + c0[1][i] * d[7] + c0[2][i] * d[8];
    double p0 = sin(lon0) * d[0], p1 = -cos(lon0) * d[0], p2 = d[1];
    u_left_jacobian(t[0] + p0, t[1] + p1, t[2] + p2, jl);
    double so0 = sin(lon0), co0 = cos(lon0), so1 = sin(lon1), co1 = cos(lon1);
    const double s1[3] = {so1, -co1, 0.0}, e1[3] = {0.0, 0.0, 1.0};
    for (int i = 0; i < 3; i++) {
        b[i][0] = jl[i][0] * so0 - jl[i][1] * co0 - s1[i];
        b[i][1] = jl[i][2] - e1[i];
    }
    for (int i = 0; i < 3; i++) {
        double cj[3];
        for (int k = 0; k < 3; k++)
            cj[k] = c1[i][0] * jl[0][k] + c1[i][1] * jl[1][k] + c1[i][2] * jl[2][k];
        rows[i][0] = c1[i][0] * b[0][0] + c1[i][1] * b[1][0] + c1[i][2] * b[2][0];
        rows[i][1] = c1[i][0] * b[0][1] + c1[i][1] * b[1][1] + c1[i][2] * b[2][1];
        for (int j = 0; j < 3; j++)
            rows[i][2 + j] = cj[0] * c0[j][0] + cj[1] * c0[j][1] + cj[2] * c0[j][2];
    }
}

/* sains.ekf._apply_reset: P <- J P J^T, symmetrised (P in place) */
static void u_apply_reset(double P[N_ERR][N_ERR], double rows[3][5])
{
    static const int cols[5] = {0, 1, 6, 7, 8};
    double nw[3][N_ERR];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < N_ERR; j++) {
            double s = rows[i][0] * P[cols[0]][j];
            for (int k = 1; k < 5; k++)
                s = s + rows[i][k] * P[cols[k]][j];
            nw[i][j] = s;
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < N_ERR; j++)
            P[6 + i][j] = nw[i][j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < N_ERR; j++) {
            double s = rows[i][0] * P[j][cols[0]];
            for (int k = 1; k < 5; k++)
                s = s + rows[i][k] * P[j][cols[k]];
            nw[i][j] = s;
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < N_ERR; j++)
            P[j][6 + i] = nw[i][j];
    for (int a = 0; a < N_ERR; a++)
        for (int b = a; b < N_ERR; b++) {
            double s = 0.5 * (P[a][b] + P[b][a]);
            P[a][b] = s;
            P[b][a] = s;
        }
}

void sains_inject_reset(double *P_, double *nav, double *sens, const double *dx);

/* sains.ekf._small_inverse: 0 when the determinant is zero (singular) */
static int u_small_inverse(int m, double S[SMALL_M][SMALL_M], double inv[SMALL_M][SMALL_M])
{
    if (m == 1) {
        if (S[0][0] == 0.0)
            return 0;
        inv[0][0] = 1.0 / S[0][0];
        return 1;
    }
    if (m == 2) {
        double det = S[0][0] * S[1][1] - S[0][1] * S[1][0];
        if (det == 0.0)
            return 0;
        inv[0][0] = S[1][1] / det;
        inv[0][1] = -S[0][1] / det;
        inv[1][0] = -S[1][0] / det;
        inv[1][1] = S[0][0] / det;
        return 1;
    }
    double a = S[0][0], b = S[0][1], c = S[0][2], d = S[1][0], e = S[1][1], f = S[1][2];
    double g = S[2][0], h = S[2][1], k = S[2][2];
    double C[3][3] = {{e * k - f * h, f * g - d * k, d * h - e * g},
                      {c * h - b * k, a * k - c * g, b * g - a * h},
                      {b * f - c * e, c * d - a * f, a * e - b * d}};
    double det = a * C[0][0] + b * C[0][1] + c * C[0][2];
    if (det == 0.0)
        return 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            inv[i][j] = C[j][i] / det;
    return 1;
}

/* a[0] b[0] + a[sa] b[sb] + ... (n terms) from the first term, left to right: sains.ekf.sum_in_order
 * of the products, the order of every sum over the rows of small_update */
static inline double dot_in_order(const double *a, int sa, const double *b, int sb, int n)
{
    double s = a[0] * b[0];
    for (int i = 1; i < n; i++)
        s = s + a[i * sa] * b[i * sb];
    return s;
}

/* sains.ekf.small_update followed by SainsEkf._inject_and_reset.  P (N_ERR x N_ERR, row-major), nav
 * (lat, lon, h, v_l[3], q_lc[4]) and sens (N_SENS) are updated in place when the update is
 * accepted and left as they were otherwise.  H: m x N_ERR, R: m x m, innov: m, consider: N_ERR bytes
 * (1: a consider state, its gain zeroed).  Returns 1 accepted, 0 not (gated out, or singular: *nis
 * is then NaN), -1 for m outside 1..SMALL_M. */
int sains_update_small(double *P_, const double *H, const double *R, const double *innov, int m, double gate,
                       const unsigned char *consider, double *nav, double *sens, double *nis_out)
{
    double (*P)[N_ERR] = (double (*)[N_ERR])P_;
    double pht[N_ERR][SMALL_M], K[N_ERR][SMALL_M], kpht[N_ERR][N_ERR], skt[SMALL_M][N_ERR];
    double S[SMALL_M][SMALL_M], Si[SMALL_M][SMALL_M], t[SMALL_M], dx[N_ERR];
    if (m < 1 || m > SMALL_M)
        return -1;
    for (int j = 0; j < m; j++) {
        int first = 1;
        for (int i = 0; i < N_ERR; i++)
            pht[i][j] = 0.0;
        for (int k = 0; k < N_ERR; k++) {
            double h = H[j * N_ERR + k];
            if (h != 0.0) {
                for (int i = 0; i < N_ERR; i++)
                    pht[i][j] = first ? P[i][k] * h : pht[i][j] + P[i][k] * h;
                first = 0;
            }
        }
    }
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) {
            double acc = 0.0;
            int first = 1;
            for (int k = 0; k < N_ERR; k++) {
                double h = H[i * N_ERR + k];
                if (h != 0.0) {
                    acc = first ? h * pht[k][j] : acc + h * pht[k][j];
                    first = 0;
                }
            }
            S[i][j] = acc + R[i * m + j];
        }
    if (!u_small_inverse(m, S, Si)) {
        *nis_out = NAN;
        return 0;
    }
    for (int j = 0; j < m; j++)
        t[j] = dot_in_order(innov, 1, &Si[0][j], SMALL_M, m);
    double nis = dot_in_order(t, 1, innov, 1, m);
    *nis_out = nis;
    if (!isfinite(nis) || nis > gate)
        return 0;
    for (int a = 0; a < N_ERR; a++)
        for (int j = 0; j < m; j++)
            K[a][j] = consider[a] ? 0.0 : dot_in_order(pht[a], 1, &Si[0][j], SMALL_M, m);
    for (int a = 0; a < N_ERR; a++)
        dx[a] = dot_in_order(K[a], 1, innov, 1, m);
    for (int a = 0; a < N_ERR; a++)
        for (int b = 0; b < N_ERR; b++)
            kpht[a][b] = dot_in_order(K[a], 1, pht[b], 1, m);
    for (int i = 0; i < m; i++)
        for (int b = 0; b < N_ERR; b++)
            skt[i][b] = dot_in_order(S[i], 1, K[b], 1, m);
    /* out = P - KPHt - KPHt^T + K S K^T, then P = (out + out^T) / 2: out overwrites P */
    for (int a = 0; a < N_ERR; a++)
        for (int b = 0; b < N_ERR; b++)
            P[a][b] = P[a][b] - kpht[a][b] - kpht[b][a] + dot_in_order(K[a], 1, &skt[0][b], N_ERR, m);
    for (int a = 0; a < N_ERR; a++)
        for (int b = a; b < N_ERR; b++) {
            double s = 0.5 * (P[a][b] + P[b][a]);
            P[a][b] = s;
            P[b][a] = s;
        }
    sains_inject_reset(P_, nav, sens, dx);
    return 1;
}

/* sains.ekf.SainsEkf._inject_and_reset of a correction dx (N_ERR) that an update of any size made:
 * nav, sens and P (N_ERR x N_ERR, row-major) in place. */
void sains_inject_reset(double *P_, double *nav, double *sens, const double *dx)
{
    double lat0 = nav[0], lon0 = nav[1], rows[3][5];
    u_inject(nav, sens, dx);
    u_reset_rows(lat0, lon0, nav[0], nav[1], dx, rows);
    u_apply_reset((double (*)[N_ERR])P_, rows);
}
