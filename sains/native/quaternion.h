/* The Hamilton product of sains.attitude.quat_mult (scalar last) and the rotation matrix of
 * sains.attitude.quat_to_mat, for the kernels that need them. */
#ifndef SAINS_NATIVE_QUATERNION_H
#define SAINS_NATIVE_QUATERNION_H

static inline void qmul(const double a[4], const double b[4], double out[4])
{
    double ax = a[0], ay = a[1], az = a[2], aw = a[3];
    double bx = b[0], by = b[1], bz = b[2], bw = b[3];
    out[0] = aw * bx + ax * bw + ay * bz - az * by;
    out[1] = aw * by - ax * bz + ay * bw + az * bx;
    out[2] = aw * bz + ax * by - ay * bx + az * bw;
    out[3] = aw * bw - ax * bx - ay * by - az * bz;
}

/* sains.attitude.quat_to_mat of q = (x, y, z, w) */
static inline void q2mat(const double q[4], double c[3][3])
{
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    c[0][0] = 1.0 - 2.0 * (y * y + z * z); c[0][1] = 2.0 * (x * y - z * w);       c[0][2] = 2.0 * (x * z + y * w);
    c[1][0] = 2.0 * (x * y + z * w);       c[1][1] = 1.0 - 2.0 * (x * x + z * z); c[1][2] = 2.0 * (y * z - x * w);
    c[2][0] = 2.0 * (x * z - y * w);       c[2][1] = 2.0 * (y * z + x * w);       c[2][2] = 1.0 - 2.0 * (x * x + y * y);
}

#endif
