"""Physical and astronomical constants, each with its source on its line."""

import math

C_MPS = 299_792_458.0  # speed of light, exact by definition of the metre (SI 1983)
AU_M = 149_597_870_700.0  # astronomical unit, IAU 2012 Resolution B2
SECONDS_PER_DAY = 86_400.0  # SI day used by IAU rotation models and SPICE
DAYS_PER_JULIAN_CENTURY = 36_525.0  # Julian century, IAU
J2000_JD_TDB = 2_451_545.0  # J2000.0 = 2000-01-01 12:00:00 TDB, IAU 1976 / SPICE
TT_MINUS_TAI_S = 32.184  # TT - TAI, IAU 1991 Resolution A4 (also naif0012.tls DELTA_T_A)
GM_SUN_M3PS2 = 1.32712440041e20  # heliocentric GM, DE421 (Folkner et al. 2008, IPN 42-178)
SCHWARZSCHILD_SUN_M = 2.0 * GM_SUN_M3PS2 / C_MPS**2  # 2 GM/c^2 of the Sun, from the two above
G0_MPS2 = 9.80665  # standard gravity, 3rd CGPM 1901 (used only for mg and ug units)

DEG = math.pi / 180.0  # radians per degree
ARCSEC = DEG / 3600.0  # radians per arcsecond
ARCMIN = DEG / 60.0  # radians per arcminute
MAS = ARCSEC / 1000.0  # radians per milliarcsecond
HOUR_S = 3600.0  # seconds per hour
JULIAN_YEAR_S = 365.25 * SECONDS_PER_DAY  # Julian year, IAU
