/* The filter's covariance propagation over one covariance interval, in C.
 *
 * A line-for-line transcription of the Python reference in sains/ekf.py: dynamics_rows (the rows of
 * the error dynamics F that are not zero, from the gravity samples that gravity_samples takes in
 * Python), transition_rows (Phi's rows, I + F dt + (F dt)^2 / 2) and propagate_blocked
 * (Phi P Phi^T + Qd), with the quat_to_mat and radii_of_curvature that they call.  Every sum is
 * the reference's, in its order (the products of matrices sum over the inner index from its first
 * term, left to right, as sains.ekf.matmul_in_order does), and the library is compiled with
 * -ffp-contract=off, so the results are the reference's bit for bit (tests/test_native.py).
 * sin, cos, tan, sqrt and pow are the C library's, which CPython's math module and float ** call.
 */
#include <math.h>
#include <string.h>

#include "quaternion.h"

#define N_ERR 53
#define N_DYN 9

/* error-state indices (sains.ekf.IDX) */
enum { I_BA = 9, I_BG = 12, I_XA = 18, I_XG = 21, I_NA = 27, I_NG = 33, I_DFL = 45, I_DGU = 47 };

/* the constants and the state of a call (prm), in this order */
enum { PR_A, PR_E2, PR_OMEGA, PR_LAT, PR_H, PR_VE, PR_VN, PR_VU, PR_QX, PR_QY, PR_QZ, PR_QW, PR_DT,
       PR_GRAD_LAT, PR_GRAD_LON, PR_GRAD_H, PR_LAST };

int sains_propagate_size(void) { return N_ERR * 100 + PR_LAST; }

/* the error-state indices this file was written for (ba, bg, xa, xg, na, ng, dfl, dgu), for the
 * loader to compare with sains.ekf.IDX */
void sains_propagate_layout(int out[8])
{
    const int idx[8] = {I_BA, I_BG, I_XA, I_XG, I_NA, I_NG, I_DFL, I_DGU};
    for (int i = 0; i < 8; i++)
        out[i] = idx[i];
}

/* sains.ekf._triad_columns: row r of F on one triad's bias, scale and nonorthogonality states */
static void triad_columns(double *r, const double c_i[3], const double m[3], int j_b, int j_x, int j_n)
{
    const double x = m[0], y = m[1], z = m[2];
    const double nj[3][6] = {{-z, y, 0.0, 0.0, 0.0, 0.0}, {0.0, 0.0, z, -x, 0.0, 0.0}, {0.0, 0.0, 0.0, 0.0, -y, x}};
    for (int j = 0; j < 3; j++) {
        r[j_b + j] = -c_i[j];
        r[j_x + j] = -c_i[j] * m[j];
    }
    double n0 = -c_i[0], n1 = -c_i[1], n2 = -c_i[2];
    for (int j = 0; j < 6; j++)
        r[j_n + j] = n0 * nj[0][j] + n1 * nj[1][j] + n2 * nj[2][j];
}

/* sains.ekf.dynamics_rows: F's first N_DYN rows.  sens: the N_ERR - 9 model parameters; f, w: the
 * interval's mean measured specific force and rate; g: the 21 gravity samples. */
static void dynamics_rows(const double *prm, const double *sens, const double *f, const double *w,
                          const double *g, double F[N_DYN][N_ERR])
{
    const double a = prm[PR_A], e2 = prm[PR_E2], om = prm[PR_OMEGA], lat = prm[PR_LAT], h = prm[PR_H];
    const double ve = prm[PR_VE], vn = prm[PR_VN], vu = prm[PR_VU];
    const double a0 = f[0], a1 = f[1], a2 = f[2];
    double sl = sin(lat), cl = cos(lat);
    double tl = sl / cl;
    double w2 = 1.0 - e2 * sl * sl;
    /* sains.geodesy.radii_of_curvature, the float path */
    double w2r = 1.0 - e2 * pow(sin(lat), 2.0);
    double rm = a * (1.0 - e2) / (w2r * sqrt(w2r)), rp = a / sqrt(w2r);
    double rm_d = 3.0 * a * (1.0 - e2) * e2 * sl * cl / pow(w2, 2.5);
    double rp_d = a * e2 * sl * cl / pow(w2, 1.5);
    double RM = rm + h, RN = rp + h;
    double c[3][3];
    q2mat(prm + PR_QX, c);
    const double *ba = sens + (I_BA - 9), *xa = sens + (I_XA - 9), *na = sens + (I_NA - 9);
    const double xy = na[0], xz = na[1], yx = na[2], yz = na[3], zx = na[4], zy = na[5];
    const double ups[3][3] = {{0.0 + xa[0], xz + 0.0, -xy + 0.0},
                              {-yz + 0.0, 0.0 + xa[1], yx + 0.0},
                              {zy + 0.0, -zx + 0.0, 0.0 + xa[2]}};
    const double am[3] = {a0, a1, a2};
    double a_c[3], f_l[3], w_il[3];
    for (int i = 0; i < 3; i++)
        a_c[i] = am[i] - (ups[i][0] * a0 + ups[i][1] * a1 + ups[i][2] * a2) - ba[i];
    for (int i = 0; i < 3; i++)
        f_l[i] = c[i][0] * a_c[0] + c[i][1] * a_c[1] + c[i][2] * a_c[2];
    const double w_im[3] = {0.0, om * cos(lat), om * sin(lat)};
    const double w_ml[3] = {-vn / (rm + h), ve / (rp + h), ve * tan(lat) / (rp + h)};
    for (int i = 0; i < 3; i++)
        w_il[i] = w_im[i] + w_ml[i];
    memset(F, 0, sizeof(double) * N_DYN * N_ERR);
    /* position (eq. 13) */
    F[0][0] = -vn * rm_d / pow(RM, 2.0);
    F[0][2] = -vn / pow(RM, 2.0);
    F[0][4] = 1.0 / RM;
    F[1][0] = ve / (RN * cl) * (tl - rp_d / RN);
    F[1][2] = -ve / (pow(RN, 2.0) * cl);
    F[1][3] = 1.0 / (RN * cl);
    F[2][5] = 1.0;
    /* rates and their partials */
    const double dwim_dlat[3] = {0.0, -om * sl, om * cl};
    const double dwml_dlat[3] = {vn * rm_d / pow(RM, 2.0), -ve * rp_d / pow(RN, 2.0),
                                 ve * (1.0 / (cl * cl) / RN - tl * rp_d / pow(RN, 2.0))};
    const double dwml_dh[3] = {vn / pow(RM, 2.0), -ve / pow(RN, 2.0), -ve * tl / pow(RN, 2.0)};
    const double dwml_dv[3][3] = {{0.0, -1.0 / RM, 0.0}, {1.0 / RN, 0.0, 0.0}, {tl / RN, 0.0, 0.0}};
    /* velocity (eq. 16) */
    const double sv[3][3] = {{0.0, -vu, vn}, {vu, 0.0, -ve}, {-vn, ve, 0.0}};
    double xs[3], wsum[3];
    for (int i = 0; i < 3; i++) {
        xs[i] = dwml_dlat[i] + 2.0 * dwim_dlat[i];
        wsum[i] = w_ml[i] + 2.0 * w_im[i];
    }
    const double sk_w[3][3] = {{0.0, -wsum[2], wsum[1]}, {wsum[2], 0.0, -wsum[0]}, {-wsum[1], wsum[0], 0.0}};
    const double sk_f[3][3] = {{0.0, -f_l[2], f_l[1]}, {f_l[2], 0.0, -f_l[0]}, {-f_l[1], f_l[0], 0.0}};
    const double sk_il[3][3] = {{0.0, -w_il[2], w_il[1]}, {w_il[2], 0.0, -w_il[0]}, {-w_il[1], w_il[0], 0.0}};
    const double d_lat = 2.0 * prm[PR_GRAD_LAT], d_lon = 2.0 * prm[PR_GRAD_LON], d_h = 2.0 * prm[PR_GRAD_H];
    for (int i = 0; i < 3; i++) {
        double *r = F[3 + i];
        double s0 = sv[i][0], s1 = sv[i][1], s2 = sv[i][2];
        r[0] = (g[i] - g[3 + i]) / d_lat + (s0 * xs[0] + s1 * xs[1] + s2 * xs[2]);
        r[1] = (g[6 + i] - g[9 + i]) / d_lon;
        r[2] = (g[12 + i] - g[15 + i]) / d_h + (s0 * dwml_dh[0] + s1 * dwml_dh[1] + s2 * dwml_dh[2]);
        for (int j = 0; j < 3; j++) {
            r[3 + j] = -sk_w[i][j] + (s0 * dwml_dv[0][j] + s1 * dwml_dv[1][j] + s2 * dwml_dv[2][j]);
            r[6 + j] = -sk_f[i][j];
        }
        triad_columns(r, c[i], am, I_BA, I_XA, I_NA);
    }
    F[3][I_DFL + 1] = g[20];
    F[4][I_DFL] = g[20];
    F[5][I_DGU] = 1.0;
    /* attitude (eq. 20) */
    for (int i = 0; i < 3; i++) {
        double *r = F[6 + i];
        r[0] = -(dwim_dlat[i] + dwml_dlat[i]);
        r[2] = -dwml_dh[i];
        for (int j = 0; j < 3; j++) {
            r[3 + j] = -dwml_dv[i][j];
            r[6 + j] = -sk_il[i][j];
        }
        triad_columns(r, c[i], w, I_BG, I_XG, I_NG);
    }
}

/* out (ni x nj) = A (ni x nk, row stride sa) times B (nk x nj, row stride sb), each sum over k from
 * its first term, left to right (sains.ekf.matmul_in_order) */
static void matmul_in_order(const double *A, int sa, const double *B, int sb, int ni, int nk, int nj,
                            double *out, int so)
{
    for (int i = 0; i < ni; i++) {
        double *o = out + i * so;
        const double a0 = A[i * sa];
        for (int j = 0; j < nj; j++)
            o[j] = a0 * B[j];
        for (int k = 1; k < nk; k++) {
            const double aik = A[i * sa + k];
            const double *bk = B + k * sb;
            for (int j = 0; j < nj; j++)
                o[j] = o[j] + aik * bk[j];
        }
    }
}

/* sains.ekf.SainsEkf.propagate_covariance without a turn: F's rows (dynamics_rows), Phi's rows
 * (transition_rows) and P <- Phi P Phi^T + Qd (propagate_blocked), P (N_ERR x N_ERR, row-major) in
 * place; f_out (N_DYN x N_ERR) receives F's rows when not NULL (the tests compare them). */
void sains_propagate(double *P_, const double *prm, const double *sens, const double *f, const double *w,
                     const double *g, const double *qc, double *f_out)
{
    double (*P)[N_ERR] = (double (*)[N_ERR])P_;
    const double dt = prm[PR_DT];
    double F[N_DYN][N_ERR], top[N_DYN][N_ERR], sq[N_DYN][N_ERR], phi[N_DYN][N_ERR];
    double M[N_DYN][N_ERR], pq[N_DYN][N_ERR], phiT[N_ERR][N_DYN], A[N_DYN][N_DYN], B[N_DYN][N_DYN];
    dynamics_rows(prm, sens, f, w, g, F);
    /* transition_rows */
    for (int i = 0; i < N_DYN; i++)
        for (int j = 0; j < N_ERR; j++)
            top[i][j] = F[i][j] * dt;
    matmul_in_order(&top[0][0], N_ERR, &top[0][0], N_ERR, N_DYN, N_DYN, N_ERR, &sq[0][0], N_ERR);
    for (int i = 0; i < N_DYN; i++)
        for (int j = 0; j < N_ERR; j++) {
            double v = top[i][j] + 0.5 * sq[i][j];
            phi[i][j] = j < N_DYN ? v + (i == j ? 1.0 : 0.0) : v;
        }
    /* propagate_blocked */
    matmul_in_order(&phi[0][0], N_ERR, &P[0][0], N_ERR, N_DYN, N_ERR, N_ERR, &M[0][0], N_ERR);
    for (int i = 0; i < N_DYN; i++)
        for (int j = 0; j < N_ERR; j++)
            pq[i][j] = phi[i][j] * qc[j];
    for (int i = 0; i < N_DYN; i++)
        for (int k = 0; k < N_ERR; k++)
            phiT[k][i] = phi[i][k];
    matmul_in_order(&M[0][0], N_ERR, &phiT[0][0], N_DYN, N_DYN, N_ERR, N_DYN, &A[0][0], N_DYN);
    matmul_in_order(&pq[0][0], N_ERR, &phiT[0][0], N_DYN, N_DYN, N_ERR, N_DYN, &B[0][0], N_DYN);
    const double hdt = 0.5 * dt;
    for (int i = 0; i < N_DYN; i++)
        for (int j = 0; j < N_DYN; j++)
            A[i][j] = A[i][j] + hdt * B[i][j];
    for (int i = 0; i < N_DYN; i++)
        A[i][i] = A[i][i] + hdt * qc[i];
    for (int i = 0; i < N_DYN; i++)
        for (int j = 0; j < N_DYN; j++)
            P[i][j] = 0.5 * (A[i][j] + A[j][i]);
    for (int i = 0; i < N_DYN; i++)
        for (int j = N_DYN; j < N_ERR; j++) {
            double v = M[i][j] + hdt * pq[i][j];
            P[i][j] = v;
            P[j][i] = v;
        }
    for (int i = N_DYN; i < N_ERR; i++)
        P[i][i] = P[i][i] + dt * qc[i];
    if (f_out)
        memcpy(f_out, F, sizeof F);
}
