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
#define STACK_STARS 10 /* sains.ekf.STACKED_MAX_STARS */
#define STACK_M (3 * STACK_STARS)

int sains_update_size(void) { return N_ERR; }
int sains_update_max_rows(void) { return SMALL_M; }
/* the scratch sains_update_stars takes: three N_ERR x N_ERR, ten N_ERR x STACK_M, three STACK_M x STACK_M */
#define STACK_WORK (3 * N_ERR * N_ERR + 10 * N_ERR * STACK_M + 3 * STACK_M * STACK_M)

int sains_update_max_stars(void) { return STACK_STARS; }
int sains_update_stars_work(void) { return STACK_WORK; }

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

/* P <- (P + P^T) / 2, in place: the symmetrisation every update and reset ends with */
static void u_symmetrize(double P[N_ERR][N_ERR])
{
    for (int a = 0; a < N_ERR; a++)
        for (int b = a; b < N_ERR; b++) {
            double s = 0.5 * (P[a][b] + P[b][a]);
            P[a][b] = s;
            P[b][a] = s;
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
    u_symmetrize(P);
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

/* sains.ekf._nis_in_order: innov^T S^-1 innov of m <= SMALL_M rows, S^-1 = Si */
static double u_nis(int m, double Si[SMALL_M][SMALL_M], const double *innov)
{
    double t[SMALL_M];
    for (int j = 0; j < m; j++)
        t[j] = dot_in_order(innov, 1, &Si[0][j], SMALL_M, m);
    return dot_in_order(t, 1, innov, 1, m);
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
    double S[SMALL_M][SMALL_M], Si[SMALL_M][SMALL_M], dx[N_ERR];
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
    double nis = u_nis(m, Si, innov);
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
    u_symmetrize(P);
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

/* sains.ekf._cholesky_in_order of S (m x m, leading dimension STACK_M): 0 when a pivot is not positive */
static int u_cholesky(int m, double (*S)[STACK_M], double (*L)[STACK_M])
{
    for (int j = 0; j < m; j++) {
        for (int i = 0; i < m; i++)
            L[j][i] = 0.0;
    }
    for (int j = 0; j < m; j++) {
        double d = S[j][j];
        if (j)
            d = d - dot_in_order(L[j], 1, L[j], 1, j);
        if (!(d > 0.0))
            return 0;
        L[j][j] = sqrt(d);
        for (int r = j + 1; r < m; r++) {
            double c = S[r][j];
            if (j)
                c = c - dot_in_order(L[r], 1, L[j], 1, j);
            L[r][j] = c / L[j][j];
        }
    }
    return 1;
}

/* sains.ekf._solve_cholesky_in_order: B (m x k, leading dimension N_ERR) overwritten by (L L^T)^-1 B;
 * z is scratch of the same shape.  Every sum runs over its terms in order; the loops run along the k
 * columns (independent sums), which the compiler vectorises without reordering any of them. */
static void u_solve_cholesky(int m, double (*restrict L)[STACK_M], double (*restrict B)[N_ERR], int k,
                             double (*restrict z)[N_ERR])
{
    double s[N_ERR];
    for (int i = 0; i < m; i++) {
        if (i == 0) {
            for (int c = 0; c < k; c++)
                z[0][c] = B[0][c] / L[0][0];
            continue;
        }
        for (int c = 0; c < k; c++)
            s[c] = L[i][0] * z[0][c];
        for (int q = 1; q < i; q++)
            for (int c = 0; c < k; c++)
                s[c] = s[c] + L[i][q] * z[q][c];
        for (int c = 0; c < k; c++)
            z[i][c] = (B[i][c] - s[c]) / L[i][i];
    }
    for (int i = m - 1; i >= 0; i--) {
        if (i == m - 1) {
            for (int c = 0; c < k; c++)
                B[i][c] = z[i][c] / L[i][i];
            continue;
        }
        for (int c = 0; c < k; c++)
            s[c] = L[i + 1][i] * B[i + 1][c];
        for (int q = i + 2; q < m; q++)
            for (int c = 0; c < k; c++)
                s[c] = s[c] + L[q][i] * B[q][c];
        for (int c = 0; c < k; c++)
            B[i][c] = (z[i][c] - s[c]) / L[i][i];
    }
}

/* out[r][0..nb) = sum over q in order of x[r][q] * Y[q][0..nb) for r < nr, q < nq: the rows of a
 * product summed over the inner index from its first term (sains.ekf.matmul_in_order), along the
 * independent output columns */
static void u_rows_in_order(int nr, int nq, int nb, const double *restrict x, int ldx,
                            const double *restrict Y, int ldy, double *restrict out, int ldo)
{
    for (int r = 0; r < nr; r++) {
        double *o = out + r * ldo;
        const double *xr = x + r * ldx;
        for (int b = 0; b < nb; b++)
            o[b] = xr[0] * Y[b];
        for (int q = 1; q < nq; q++) {
            const double xq = xr[q], *y = Y + q * ldy;
            for (int b = 0; b < nb; b++)
                o[b] = o[b] + xq * y[b];
        }
    }
}

/* SainsEkf._star_frame with sains.ekf.star_frame_products, _star_gates and stacked_update, then
 * _inject_and_reset: the frame's n stars (H: 3n x N_ERR, R: 3n x 3n, innov: 3n) gated one by one at
 * the prior against gate (ok_out: n bytes, nis_out: n), and two or more that pass updated at once.
 * Returns the number of stars of the stacked update (P, nav and sens updated in place); 0 when fewer
 * than two pass (nothing done: the caller updates with one alone); -1 when the stacked update cannot be
 * made (S not positive definite, or its normalised innovation not finite: nothing done); -2 for n
 * outside 1..STACK_STARS.  work: STACK_WORK doubles of scratch (sains_update_stars_work()). */
int sains_update_stars(double *P_, const double *H, const double *R, const double *innov, int n, double gate,
                       const unsigned char *consider, double *nav, double *sens, unsigned char *ok_out,
                       double *nis_out, double *work)
{
    double (*P)[N_ERR] = (double (*)[N_ERR])P_;
    /* the matrices in the caller's workspace (STACK_WORK doubles), not on the stack (a host's thread may
     * have a small one) nor in statics (the filters of several threads may call at once) */
    double *w = work;
#define CARVE(name, rows, cols_) double (*name)[cols_] = (double (*)[cols_])w; w += (rows) * (cols_)
    CARVE(pc, N_ERR, N_ERR); CARVE(kpht, N_ERR, N_ERR); CARVE(ksk, N_ERR, N_ERR);
    CARVE(hc, N_ERR, STACK_M); CARVE(pht, N_ERR, STACK_M); CARVE(phc, N_ERR, STACK_M); CARVE(kr, N_ERR, STACK_M);
    CARVE(kt, STACK_M, N_ERR); CARVE(zs, STACK_M, N_ERR); CARVE(phs, STACK_M, N_ERR); CARVE(skt, STACK_M, N_ERR);
    CARVE(hr, STACK_M, N_ERR);
    CARVE(S, STACK_M, STACK_M); CARVE(Ss, STACK_M, STACK_M); CARVE(L, STACK_M, STACK_M);
#undef CARVE
    double inn[STACK_M] = {0.0}, dx[N_ERR];
    int cols[N_ERR], sel[STACK_M];
    if (n < 1 || n > STACK_STARS)
        return -2;
    const int m = 3 * n;
    int nc = 0;
    for (int k = 0; k < N_ERR; k++) {
        int any = 0;
        for (int j = 0; j < m; j++)
            any |= H[j * N_ERR + k] != 0.0;
        if (any)
            cols[nc++] = k;
    }
    /* PHt = P[:, cols] H[:, cols]^T and S = H[:, cols] PHt[cols] + R, in order (star_frame_products) */
    for (int c = 0; c < nc; c++)
        for (int j = 0; j < m; j++)
            hc[c][j] = H[j * N_ERR + cols[c]];
    for (int a = 0; a < N_ERR; a++)
        for (int c = 0; c < nc; c++)
            pc[a][c] = P[a][cols[c]];
    if (nc) {
        u_rows_in_order(N_ERR, nc, m, &pc[0][0], N_ERR, &hc[0][0], STACK_M, &pht[0][0], STACK_M);
        for (int i = 0; i < m; i++)
            for (int c = 0; c < nc; c++)
                hr[i][c] = H[i * N_ERR + cols[c]];
        for (int c = 0; c < nc; c++)
            for (int j = 0; j < m; j++)
                phc[c][j] = pht[cols[c]][j];
        u_rows_in_order(m, nc, m, &hr[0][0], N_ERR, &phc[0][0], STACK_M, &S[0][0], STACK_M);
        for (int i = 0; i < m; i++)
            for (int j = 0; j < m; j++)
                S[i][j] = S[i][j] + R[i * m + j];
    } else {
        for (int a = 0; a < N_ERR; a++)
            for (int j = 0; j < m; j++)
                pht[a][j] = 0.0;
        for (int i = 0; i < m; i++)
            for (int j = 0; j < m; j++)
                S[i][j] = R[i * m + j];
    }
    /* each star's gate (_star_gates) */
    int n_ok = 0;
    for (int s = 0; s < n; s++) {
        double b[SMALL_M][SMALL_M], bi[SMALL_M][SMALL_M];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                b[i][j] = S[3 * s + i][3 * s + j];
        double nis = NAN;
        if (u_small_inverse(3, b, bi))
            nis = u_nis(3, bi, innov + 3 * s);
        nis_out[s] = nis;
        ok_out[s] = isfinite(nis) && nis <= gate;
        n_ok += ok_out[s];
    }
    if (n_ok < 2)
        return 0;
    /* the stacked update of the stars that pass (stacked_update) */
    int ms = 0;
    for (int s = 0; s < n; s++)
        if (ok_out[s])
            for (int i = 0; i < 3; i++)
                sel[ms++] = 3 * s + i;
    for (int i = 0; i < ms; i++) {
        inn[i] = innov[sel[i]];
        for (int j = 0; j < ms; j++)
            Ss[i][j] = S[sel[i]][sel[j]];
        for (int a = 0; a < N_ERR; a++)
            phs[i][a] = pht[a][sel[i]]; /* PHt^T of the rows that pass */
    }
    if (!u_cholesky(ms, Ss, L))
        return -1;
    for (int i = 0; i < ms; i++)
        kt[i][0] = inn[i];
    u_solve_cholesky(ms, L, kt, 1, zs); /* S^-1 innov, by the same substitution as K (one column) */
    double nis = kt[0][0] * inn[0];
    for (int i = 1; i < ms; i++)
        nis = nis + kt[i][0] * inn[i];
    if (!isfinite(nis))
        return -1;
    for (int i = 0; i < ms; i++)
        for (int a = 0; a < N_ERR; a++)
            kt[i][a] = phs[i][a];
    u_solve_cholesky(ms, L, kt, N_ERR, zs); /* K^T */
    for (int i = 0; i < ms; i++)
        for (int a = 0; a < N_ERR; a++)
            if (consider[a])
                kt[i][a] = 0.0;
    /* dx = K innov; K PHt^T; S K^T; K (S K^T), each over the rows that pass, in order */
    for (int a = 0; a < N_ERR; a++)
        dx[a] = kt[0][a] * inn[0];
    for (int j = 1; j < ms; j++)
        for (int a = 0; a < N_ERR; a++)
            dx[a] = dx[a] + kt[j][a] * inn[j];
    for (int a = 0; a < N_ERR; a++)
        for (int j = 0; j < ms; j++)
            kr[a][j] = kt[j][a];
    u_rows_in_order(N_ERR, ms, N_ERR, &kr[0][0], STACK_M, &phs[0][0], N_ERR, &kpht[0][0], N_ERR);
    u_rows_in_order(ms, ms, N_ERR, &Ss[0][0], STACK_M, &kt[0][0], N_ERR, &skt[0][0], N_ERR);
    u_rows_in_order(N_ERR, ms, N_ERR, &kr[0][0], STACK_M, &skt[0][0], N_ERR, &ksk[0][0], N_ERR);
    /* out = P - KPHt - KPHt^T + K S K^T, then P = (out + out^T) / 2: out overwrites P */
    for (int a = 0; a < N_ERR; a++)
        for (int b = 0; b < N_ERR; b++)
            P[a][b] = P[a][b] - kpht[a][b] - kpht[b][a] + ksk[a][b];
    u_symmetrize(P);
    sains_inject_reset(P_, nav, sens, dx);
    return ms / 3;
}
