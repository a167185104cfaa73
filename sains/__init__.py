"""sains: a stellar-aided inertial navigation system for the Moon and Mars.

Conventions (written once, here; every module follows them)
============================================================

Frames (one letter each)
------------------------
``j``  J2000 / ICRF: the inertial celestial frame of the star catalogue and of
       SPICE's ``J2000`` frame (SPICE treats J2000 and ICRF as the same frame;
       so do we).
``i``  planet-centred inertial (the paper's MCI): z along the body's pole of
       date, x along the ascending node of the body's equator on the J2000
       equator (the "IAU vector").
``m``  planet-fixed (the paper's MCMF; SPICE's ``IAU_MARS``/``IAU_MOON``):
       z along the pole, x through the prime meridian.
``l``  locally level east-north-up on the reference ellipsoid at the
       vehicle (x east, y north, z along the outward ellipsoid normal).
``c``  case (IMU) frame, fixed to the vehicle.
``s``  star-camera frame (the camera's axes as mounted in the case frame).

Rotations
---------
``mat_ab`` maps b-components to a-components: ``x_a = mat_ab @ x_b``.  So
``mat_mj`` takes a J2000 vector to planet-fixed components, and ``mat_lc``
takes case components to east-north-up.  Relative rates use two-frame
subscripts and a resolving-frame suffix: ``omega_ic_c`` is the rate of c
relative to i, resolved in c.

Quaternions are Hamilton, scalar *last*, ``q = [q1, q2, q3, q4]`` with
``q4`` the scalar (the paper's ordering).  ``q_lc`` is the attitude whose
rotation matrix is ``mat_lc``.  Its kinematics, ``dq_lc/dt = 1/2 q_lc (x)
[omega_lc_c, 0]``, are the paper's equations (20)-(21) (``B(Q)`` is the
left-multiplication matrix of that product).  The matrix printed as the
paper's equation (22) is the transpose of ``mat_lc`` (Shuster's attitude
matrix); we keep the paper's kinematics and use ``mat_lc`` consistently, so
the paper's ``T_lc^T T_lm s_m`` (equation 9) is ``mat_lc.T @ mat_lm @ s_m``.

Units
-----
SI throughout the code: metres, seconds, radians, m/s^2, rad/s.  Degrees,
arcseconds, mg, deg/h, ppm, ug/sqrt(Hz) and deg/sqrt(h) appear only at the
user interface (CLI, scenario files, the instrument tables) and are
converted by the explicit functions in :mod:`sains.units`.  Every raw float
name carries its unit as a suffix (``h_m``, ``t_tdb_s``,
``accel_bias_sigma_mps2``).  White noise is specified by its root power
spectral density (``m/s^2/sqrt(Hz)`` = velocity random walk in
``m/s/sqrt(s)``; ``rad/s/sqrt(Hz)`` = angle random walk in
``rad/sqrt(s)``); a sample of a white sequence at interval ``dt`` has the
standard deviation ``root_psd / sqrt(dt)`` (the paper's "intensity
covariance V/dt").

Names
-----
A name is built as ``<quantity>[_<qualifier>][_<frames>][_<unit>]``, and each
suffix has one meaning:

* the **unit** comes last: ``_m`` metres, ``_s`` seconds, ``_rad``, ``_mps``,
  ``_mps2``, ``_radps``, ``_hz``; dimensionless quantities have none.  Root
  power spectral densities are ``<unit>_per_rthz`` (``_mps2_per_rthz``,
  ``_radps_per_rthz``), and nothing else is;
* **frame letters** (above) come before the unit: ``f_ic_c_mps2`` is the
  specific force of c relative to i, in c, in m/s^2; ``s_m`` is a star
  direction in frame m (a unit vector, so no unit suffix);
* **qualifiers** come before the frames: ``_meas`` measured (``h_meas_m``,
  ``dv_meas_c_mps``), ``_true`` the simulated truth (``lat_true_rad``),
  ``_sigma`` a 1-sigma (``accel_bias_sigma_mps2``; a prior 1-sigma of the
  initial state is ``init_sigma_...``, the current one ``sigma_...``), ``_sub``
  one row per sub-interval of the communication step (``dv_sub_c_mps``, with
  its count ``imu_sub_count``: see the vehicle's ``substeps``).

A parameter has the same name from the scenario file to the FMU variable to
the filter, but for its unit suffix: ``[imu] accel_bias_sigma_mg`` sets the
IMU's ``accel_bias_sigma_mps2`` and, unless ``[ekf]`` says otherwise, the
filter's parameter of the same name (the user units and their suffixes are the
one table :data:`sains.units.USER_UNITS`).

Time
----
Inside the code time is TDB seconds past J2000 (2000-01-01 12:00:00 TDB),
named ``t_tdb_s``, which is SPICE's "ephemeris time".  UTC enters and leaves
only through :mod:`sains.timescales`, using the NAIF leap-second kernel.
Simulation time inside a co-simulation is ``t_s``, seconds since the
scenario epoch.

Geodetic coordinates
--------------------
Planetodetic latitude ``lat_rad`` (angle of the ellipsoid normal to the
equator), east longitude ``lon_rad`` and height ``h_m`` above the reference
ellipsoid of the body.  Planetocentric coordinates are named as such.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
