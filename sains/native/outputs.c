/* The filter block's outputs of its estimate and covariance, written into the block's store, in C.
 *
 * A transcription of the Python reference (sains.blocks.ekf.SainsEkfBlock._write with
 * sains.ekf.SainsEkf.sigmas, position_cov_enu_m2 and healthy), every operation in its order,
 * compiled with -ffp-contract=off: the same bits (tests/test_native.py).
 *
 *   the estimate: st (lat, lon, h, v_l, q_lc) and sens, copied;
 *   the 1-sigma:  sqrt(max(P_kk, 0)), numpy's maximum (a NaN kept, -0 kept);
 *   the position covariance in metres, J P J^T with J = [[0, a, 0], [b, 0, 0], [0, 0, 1]]
 *   (a = (R_p + h) cos(lat), b = R_m + h), multiplied out: entry (i, j) is (s_i P[p_i][p_j]) s_j with
 *   s = (a, b, 1), p = (1, 0, 2); and its east, north and up 1-sigma.
 *
 * dst: the store slots, in this order: N_ERR sigmas, 9 covariance entries by rows, 3 (east, north,
 * up), 10 of the estimate, N_SENS instrument estimates (OUT_SLOTS in all).  Returns 1 when the
 * covariance, the estimate and the instrument estimates are finite and the covariance's diagonal is
 * non-negative (SainsEkf.healthy), else 0.
 */

#include <math.h>

#include "vec3.h"

#define N_ERR 53
#define N_SENS (N_ERR - 9)
#define OUT_SLOTS (N_ERR + 9 + 3 + 10 + N_SENS)

int sains_outputs_slots(void) { return OUT_SLOTS; }

int sains_filter_outputs(const double *P, const double *st, const double *sens, double a, double b, double *r,
                         const int *dst)
{
    int ok = 1;
    for (int k = 0; k < N_ERR; k++) {
        double d = P[k * N_ERR + k];
        if (!(d >= 0.0))
            ok = 0;
        r[dst[k]] = sqrt(np_maximum(d, 0.0));
    }
    const int *dc = dst + N_ERR;
    double s[3] = {a, b, 1.0};
    static const int p[3] = {1, 0, 2};
    double cov[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            cov[i][j] = (s[i] * P[p[i] * N_ERR + p[j]]) * s[j];
            r[dc[3 * i + j]] = cov[i][j];
        }
    const int *de = dc + 9;
    for (int i = 0; i < 3; i++)
        r[de[i]] = sqrt(np_maximum(cov[i][i], 0.0));
    const int *dn = de + 3;
    for (int k = 0; k < 10; k++) {
        r[dn[k]] = st[k];
        if (!isfinite(st[k]))
            ok = 0;
    }
    const int *ds = dn + 10;
    for (int k = 0; k < N_SENS; k++) {
        r[ds[k]] = sens[k];
        if (!isfinite(sens[k]))
            ok = 0;
    }
    if (ok)
        for (int k = 0; k < N_ERR * N_ERR; k++)
            if (!isfinite(P[k])) {
                ok = 0;
                break;
            }
    return ok;
}
