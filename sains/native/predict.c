/* The filter's star predictions and their Jacobian, in C.
 *
 * A line-for-line transcription of sains.ekf.star_predictions with quat_to_mat, mat_lm,
 * mat_lm_partials, nonorthogonality_matrix and _skews: each star's predicted unit vector in the case
 * frame, y = M_s (mat_lc^T mat_lm s_m' + b_s), and its 3 x N_ERR block of H.  The Python sums every
 * product of three-vectors and 3x3 matrices in one order (_mm3, _rows3: (a0 b0 + a1 b1) + a2 b2),
 * which this file keeps; compiled with -ffp-contract=off, it gives the Python's bits
 * (tests/test_native.py).
 */
#include <math.h>

#include "quaternion.h"
#include "vec3.h"

#define N_ERR 53
/* the error-state indices of the star camera's states and the frame rotation (sains.ekf.IDX) */
enum { I_BS = 15, I_XS = 24, I_NS = 39, I_ROT = 48 };

void sains_star_layout(int out[4])
{
    const int idx[4] = {I_BS, I_XS, I_NS, I_ROT};
    for (int i = 0; i < 4; i++)
        out[i] = idx[i];
}

/* _mm3: out = a b, the sums in order */
static void mm3(const double a[3][3], const double b[3][3], double out[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            out[i][j] = (a[i][0] * b[0][j] + a[i][1] * b[1][j]) + a[i][2] * b[2][j];
}

/* _rows3 of one row: out = v b */
static void row3(const double v[3], const double b[3][3], double out[3])
{
    for (int j = 0; j < 3; j++)
        out[j] = (v[0] * b[0][j] + v[1] * b[1][j]) + v[2] * b[2][j];
}

/* _skews of one row */
static void skew3(const double v[3], double s[3][3])
{
    s[0][0] = 0.0;   s[0][1] = -v[2]; s[0][2] = v[1];
    s[1][0] = v[2];  s[1][1] = 0.0;   s[1][2] = -v[0];
    s[2][0] = -v[1]; s[2][1] = v[0];  s[2][2] = 0.0;
}

static void transpose3(const double a[3][3], double t[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t[i][j] = a[j][i];
}

/* star_predictions: nav = (lat, lon, h, v_l[3], q_lc[4]), sens (N_ERR - 9), s_m (n x 3); y (n x 3) and
 * H (3n x N_ERR, row-major) written whole */
void sains_star_predictions(const double *nav, const double *sens, const double *s_m, int n, double *y,
                            double *H)
{
    const double lat = nav[0], lon = nav[1];
    const double *rot = sens + (I_ROT - 9), *b_s = sens + (I_BS - 9), *xs = sens + (I_XS - 9);
    const double *nu = sens + (I_NS - 9);
    double c_lc[3][3], c_cl[3][3], c_lm[3][3], c_ml[3][3], d_lat[3][3], d_lon[3][3];
    q2mat(nav + 6, c_lc);
    transpose3(c_lc, c_cl);
    const double sl = sin(lat), cl = cos(lat), so = sin(lon), co = cos(lon);
    /* sains.geodesy.mat_lm and sains.ekf.mat_lm_partials */
    const double lm[3][3] = {{-so, co, 0.0}, {-sl * co, -sl * so, cl}, {cl * co, cl * so, sl}};
    const double dla[3][3] = {{0.0, 0.0, 0.0}, {-cl * co, -cl * so, -sl}, {-sl * co, -sl * so, cl}};
    const double dlo[3][3] = {{-co, -so, 0.0}, {sl * so, -sl * co, 0.0}, {-cl * so, cl * co, 0.0}};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            c_lm[i][j] = lm[i][j];
            d_lat[i][j] = dla[i][j];
            d_lon[i][j] = dlo[i][j];
        }
    transpose3(c_lm, c_ml);
    /* M_s = (I + Y(ns)) + diag(xs), elementwise as numpy adds them */
    const double xy = nu[0], xz = nu[1], yx = nu[2], yz = nu[3], zx = nu[4], zy = nu[5];
    const double Y[3][3] = {{0.0, xz, -xy}, {-yz, 0.0, yx}, {zy, -zx, 0.0}};
    double m_s[3][3], m_st[3][3], mct[3][3], t[3][3], a_lat[3][3], a_lon[3][3], a_latt[3][3], a_lont[3][3];
    double nmct[3][3], b_rot[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            m_s[i][j] = ((i == j ? 1.0 : 0.0) + Y[i][j]) + (i == j ? xs[i] : 0.0);
    transpose3(m_s, m_st);
    mm3(m_s, c_cl, mct);
    mm3(mct, d_lat, a_lat);
    mm3(mct, d_lon, a_lon);
    transpose3(a_lat, a_latt);
    transpose3(a_lon, a_lont);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            nmct[i][j] = -mct[i][j];
    mm3(nmct, c_lm, b_rot);
    const int any_rot = rot[0] != 0.0 || rot[1] != 0.0 || rot[2] != 0.0;
    for (int s = 0; s < n; s++) {
        const double *s0 = s_m + 3 * s;
        double sm[3], s_l[3], u[3], sk[3][3], h_att[3][3], h_rot[3][3], c0, c1, c2;
        if (any_rot) { /* s_m0 + np.cross(rot, s_m0) */
            c0 = rot[1] * s0[2] - rot[2] * s0[1];
            c1 = rot[2] * s0[0] - rot[0] * s0[2];
            c2 = rot[0] * s0[1] - rot[1] * s0[0];
            sm[0] = s0[0] + c0;
            sm[1] = s0[1] + c1;
            sm[2] = s0[2] + c2;
        } else {
            sm[0] = s0[0];
            sm[1] = s0[1];
            sm[2] = s0[2];
        }
        row3(sm, c_ml, s_l);
        row3(s_l, c_lc, t[0]);
        for (int i = 0; i < 3; i++)
            u[i] = t[0][i] + b_s[i];
        row3(u, m_st, y + 3 * s);
        double *h = H + 3 * s * N_ERR;
        for (int i = 0; i < 3 * N_ERR; i++)
            h[i] = 0.0;
        double r_lat[3], r_lon[3];
        row3(sm, a_latt, r_lat);
        row3(sm, a_lont, r_lon);
        skew3(s_l, sk);
        mm3(mct, sk, h_att);
        skew3(s0, sk);
        mm3(b_rot, sk, h_rot);
        for (int i = 0; i < 3; i++) {
            double *hr = h + i * N_ERR;
            hr[0] = r_lat[i];
            hr[1] = r_lon[i];
            for (int j = 0; j < 3; j++) {
                hr[6 + j] = h_att[i][j];
                hr[I_BS + j] = m_s[i][j];
                hr[I_ROT + j] = h_rot[i][j];
            }
            hr[I_XS + i] = u[i];
        }
        h[0 * N_ERR + I_NS] = -u[2];
        h[0 * N_ERR + I_NS + 1] = u[1];
        h[1 * N_ERR + I_NS + 2] = u[2];
        h[1 * N_ERR + I_NS + 3] = -u[0];
        h[2 * N_ERR + I_NS + 4] = -u[1];
        h[2 * N_ERR + I_NS + 5] = u[0];
    }
}

/* star_frame_setup (sains.ekf): the frame's innovations r (3n), stacked H (3n x N_ERR) and block-diagonal R
 * (3n x 3n, written whole) from the almanac's s_m and the measured s_meas (n x 3 each, n <= FRAME_MAX);
 * prm: the white variance, the almanac's, the exposure and the camera's rate (3): FS_LAST numbers */
enum { FS_R_STAR, FS_R_ALMANAC, FS_EXPOSURE, FS_OMEGA, FS_LAST = FS_OMEGA + 3 };
#define FRAME_MAX 10

int sains_star_frame_size(void) { return FRAME_MAX * 100 + FS_LAST; }

int sains_star_frame_setup(const double *nav, const double *sens, const double *s_m, const double *s_meas, int n,
                           const double *prm, double *r, double *H, double *R)
{
    double y[3 * FRAME_MAX];
    if (n < 1 || n > FRAME_MAX)
        return -1;
    sains_star_predictions(nav, sens, s_m, n, y, H);
    const double r_star = prm[FS_R_STAR], r_alm = prm[FS_R_ALMANAC], exposure = prm[FS_EXPOSURE];
    const double *w = prm + FS_OMEGA;
    const int m = 3 * n;
    for (int k = 0; k < m * m; k++)
        R[k] = 0.0;
    for (int j = 0; j < n; j++) {
        const double *yj = y + 3 * j;
        double u[3];
        double nrm = sqrt(dot3(yj, yj));
        for (int a = 0; a < 3; a++) {
            r[3 * j + a] = s_meas[3 * j + a] - yj[a];
            u[a] = yj[a] / nrm;
        }
        double smear = 0.0;
        if (exposure > 0.0) {
            double c[3], st[3];
            cross3(w, u, c);
            for (int a = 0; a < 3; a++)
                st[a] = exposure * c[a];
            smear = dot3(st, st) / 12.0;
        }
        double white = r_star + smear;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                double d = a == b ? 1.0 : 0.0;
                R[(3 * j + a) * m + 3 * j + b] = white * d + r_alm * (d - u[a] * u[b]);
            }
    }
    return 0;
}
