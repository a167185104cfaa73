/* The Hamilton product of sains.attitude.quat_mult (scalar last), for the kernels that need it. */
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

#endif
