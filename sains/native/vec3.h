/* Three-vector sums in the order the Python references write them, for the kernels that need them:
 * a dot product (a0 b0 + a1 b1) + a2 b2 (sains.almanac._dot3), and a 3x3 matrix by rows times a
 * vector, each row such a dot product (sains.geodesy.mat3_rows for one row). */
#ifndef SAINS_NATIVE_VEC3_H
#define SAINS_NATIVE_VEC3_H

static inline double dot3(const double *a, const double *b)
{
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2];
}

/* out = m x, m by rows (out must not be x) */
static inline void rows3(const double *m, const double *x, double *out)
{
    for (int i = 0; i < 3; i++)
        out[i] = dot3(m + 3 * i, x);
}

#endif
