/* Three-vector arithmetic in the order the Python references write it, for the kernels that need it:
 * a dot product (a0 b0 + a1 b1) + a2 b2 (sains.geodesy.dot3_rows), a 3x3 matrix by rows times a
 * vector, each row such a dot product (sains.geodesy.mat3_rows for one row), the cross product
 * (sains.geodesy.cross_rows: products, then their difference) and numpy's maximum. */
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

/* out = a x b (out must be neither) */
static inline void cross3(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* np.maximum: the first argument when it is not below the second or is NaN, else the second */
static inline double np_maximum(double a, double b)
{
    return (a >= b || a != a) ? a : b;
}

#endif
