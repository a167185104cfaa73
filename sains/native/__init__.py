"""Compiled kernels of the hot paths: optional, and bit for bit the Python reference.

Twelve C files, transcriptions of Python functions that stay the reference:

* ``mechanization.c``: the filter's corrections of the increments and its mechanization of a case at
  rest over the IMU intervals of a communication step (:meth:`sains.ekf.SainsEkf.propagate_intervals`);
* ``gravity_sh.c``: the spherical-harmonic gravitation of a field of low degree at a point
  (:func:`sains.gravity._sh_scalar`), and the filter's seven gravity samples of a covariance interval
  (:func:`sains.ekf.gravity_samples`);
* ``update.c``: the filter's measurement update of at most three rows (the altimeter, the ZUPT, the
  odometer, a star alone) with its injection and covariance reset (:func:`sains.ekf.small_update`,
  ``SainsEkf._inject_and_reset``), a star frame's gates and stacked update
  (``SainsEkf._star_frame``: :func:`sains.ekf.star_frame_products`, :func:`sains.ekf.stacked_update`),
  and the injection and reset alone;
* ``propagate.c``: the filter's covariance propagation over a covariance interval, the error dynamics'
  rows from the gravity samples Python takes, the transition's rows and the blocked product
  (:func:`sains.ekf.dynamics_rows`, :func:`sains.ekf.transition_rows`, :func:`sains.ekf.propagate_blocked`);
* ``sensing.c``: the simulated vehicle's true specific force and rate of a case at rest over a step's
  sub-intervals (``sains.blocks.vehicle.Vehicle._sense_static``): the truth's model, which shares only
  the library with the filter's;
* ``predict.c``: the filter's star predictions and their stacked Jacobian
  (:func:`sains.ekf.star_predictions`), and a frame's innovations and noise with them
  (:func:`sains.ekf.star_frame_setup`);
* ``imu.c``: the simulated IMU's increments of a step from the normals its generator drew
  (``sains.blocks.imu.Imu.step``): the truth's model;
* ``apparent.c``: the almanac's apparent places of stars (:func:`sains.almanac.apparent_directions_j`),
  for the camera's almanac and the filter's, each with its own catalogue, ephemeris and rotation;
* ``ephemeris.c``: the barycentric states of the almanac's bodies from the Chebyshev segments of the
  JPL kernel (:meth:`sains.ephemeris.Ephemeris.states` with ``_ChebSegment.state``);
* ``camera.c``: the simulated star camera's measurements of a frame's stars, its almanac error, eq. (7)
  and noise from the normals its generator drew (``sains.blocks.star_sensor.StarSensor._measurements``):
  the truth's model;
* ``outputs.c``: the filter block's outputs of its estimate and covariance, written into its store
  (``sains.blocks.ekf.SainsEkfBlock._write``: ``SainsEkf.sigmas``, ``position_cov_enu_m2``, ``healthy``);
* ``floatrepr.c``: rows of doubles as the CSV lines of their Python ``repr`` (the shortest decimal that
  reads back to the double, by Schubfach, with the powers of ten of ``pow10_table.h``), for the results'
  time series (``orchestrator.stream.csv_bytes``): the same bytes as ``repr``.

``pip install`` compiles them into ``_kernels*.so`` beside this file (``[tool.setuptools]
ext-modules`` in ``pyproject.toml``; ``optional``: without a C compiler the install goes on without
it), and again with ``-mavx2`` into ``_kernels_avx2*.so``, which is loaded where the CPU has AVX2
(the baseline library's ``sains_cpu_avx2`` says so; ``SAINS_NATIVE=baseline`` keeps the baseline): the
same operations four doubles at a time, no fused multiply-adds, the same bits.  The library is loaded
with ctypes: plain C, no Python API, so one build serves every interpreter and every FMU that carries this package (``fmus/build.py`` copies the package whole).

Each kernel does only what it transcribes and hands the rest back (a turning case, a gravity
refresh, the end of a covariance interval), and ``tests/test_native.py`` checks that the two give the
same bits.  The Python references of ``update.c`` and ``propagate.c`` write their sums out in one
order (scalar sums, :func:`sains.ekf.matmul_in_order`), and so do the almanac's
(``sains.geodesy.dot3_rows``), where they used numpy's matrix products, whose
order BLAS chooses by CPU: a reordering against the code before them, bounded in README ("Measured
speed") with ``benchmarks/compare_results.py``.  ``SAINS_NATIVE=0`` in the environment turns the kernels off (read at import); the functions
below are then None, as when the library is missing or of another interface version.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

__all__ = [
    "ACCEPTED",
    "APPARENT",
    "APPARENT_ABERRATION",
    "APPARENT_DEFLECTOR",
    "APPARENT_FRAME",
    "APPARENT_MAX_DEFLECTORS",
    "APPARENT_PARALLAX",
    "APPARENT_PROPER_MOTION",
    "APPARENT_TURN",
    "CAMERA_PARAM_SIZE",
    "COVARIANCE_DUE",
    "CSV_ROWS",
    "DONE",
    "EPHEMERIS",
    "FILTER_OUTPUTS",
    "GRAVITY_MOVE",
    "GRAVITY_SAMPLES",
    "GRAVITY_SAMPLES_SIZE",
    "IMU_INCREMENTS",
    "IMU_PARAM_SIZE",
    "INJECT_RESET",
    "MECHANIZATION",
    "OUTPUT_SLOTS",
    "PARAM_SIZE",
    "PROPAGATE",
    "PROPAGATE_LAYOUT",
    "PROPAGATE_SIZE",
    "REPR_MAX",
    "SENSE_STATIC",
    "SENSING_SIZE",
    "SH_MAX_DEGREE",
    "SH_SCALAR",
    "STAR_FRAME_PARAM_SIZE",
    "STAR_FRAME_SETUP",
    "STAR_LAYOUT",
    "STAR_MEASURE",
    "STAR_PREDICTIONS",
    "STATE_SIZE",
    "TURNING",
    "UPDATE_MAX_ROWS",
    "UPDATE_MAX_STARS",
    "UPDATE_SIZE",
    "UPDATE_SMALL",
    "UPDATE_STARS",
    "UPDATE_STARS_WORK",
    "VERSION",
    "describe",
]

#: the kernels' interface version (``SAINS_NATIVE_VERSION`` in mechanization.c): a library of another
#: version (a stale build) is not used
VERSION = 8
#: why ``sains_mechanize`` returned (mechanization.c)
DONE, COVARIANCE_DUE, TURNING, GRAVITY_MOVE = 0, 1, 2, 3
#: the lengths of its state and parameter arrays (mechanization.c's ST_LAST and P_LAST)
STATE_SIZE, PARAM_SIZE = 21, 19
#: what ``sains_update_small`` returns for an accepted update (update.c)
ACCEPTED = 1
#: the error-state size and the most rows of ``sains_update_small`` (update.c's N_ERR and SMALL_M;
#: sains.ekf.N_ERR and SMALL_UPDATE_ROWS)
UPDATE_SIZE, UPDATE_MAX_ROWS = 53, 3
#: the most stars of ``sains_update_stars`` (update.c's STACK_STARS; sains.ekf.STACKED_MAX_STARS)
UPDATE_MAX_STARS = 10
#: the error-state indices ``predict.c`` was written for (its I_BS, I_XS, I_NS, I_ROT), read from the library
#: (empty without it): sains.ekf uses the compiled star kernels only when they are its own
STAR_LAYOUT: dict[str, int] = {}
#: the doubles of scratch ``sains_update_stars`` takes (update.c's STACK_WORK), read from the library
UPDATE_STARS_WORK = 0
#: ``sains_propagate_size()``: 100 N_ERR plus the length of its parameter array (propagate.c's PR_LAST)
PROPAGATE_SIZE = 53 * 100 + 16
#: the error-state indices ``propagate.c`` was written for (its I_BA ... I_DGU), read from the library
#: (empty without it): sains.ekf uses the compiled update and propagation only when they are its own
PROPAGATE_LAYOUT: dict[str, int] = {}
#: the length of ``sains_sense_static``'s array of constant frames (sensing.c's FR_LAST)
SENSING_SIZE = 27
#: the length of ``sains_gravity_samples``'s array of constants (gravity_sh.c's GS_LAST)
GRAVITY_SAMPLES_SIZE = 8
#: the highest degree of ``sains_sh_scalar`` (gravity_sh.c's SH_MAX, sains.gravity._SCALAR_MAX_DEGREE)
SH_MAX_DEGREE = 14
#: the length of ``sains_imu_increments``'s array of constant errors (imu.c's IP_LAST)
IMU_PARAM_SIZE = 24
#: the store slots ``sains_filter_outputs`` writes (outputs.c's OUT_SLOTS): the 53 sigmas, the 9 entries of the
#: position covariance, its 3 sigmas, the 10 numbers of the estimate and the 44 instrument estimates
OUTPUT_SLOTS = 53 + 9 + 3 + 10 + 44
#: the length of ``sains_star_frame_setup``'s array of the frame's noise parameters (predict.c's FS_LAST)
STAR_FRAME_PARAM_SIZE = 6
#: the length of ``sains_star_measure``'s array of the frame's constants (camera.c's CM_LAST)
CAMERA_PARAM_SIZE = 23
#: the most bytes of one value's repr in ``sains_csv_rows``'s lines (floatrepr.c's sains_repr_max)
REPR_MAX = 24
#: the switches of ``sains_apparent`` (apparent.c's AP_*), read from the library (0 without it)
APPARENT_PROPER_MOTION = APPARENT_PARALLAX = APPARENT_ABERRATION = APPARENT_TURN = 0
#: the length of apparent.c's frame before the deflectors (FM_DEFL), of a deflector's part (DF_LAST) and the
#: most deflectors (MAX_DEFLECTORS), read from the library; its star table has the rows of
#: ``sains.almanac._star_table_of`` (SR_LAST = 7)
APPARENT_FRAME = APPARENT_DEFLECTOR = APPARENT_MAX_DEFLECTORS = 0
_APPARENT_ROW = 7

_HERE = Path(__file__).resolve().parent


_P, _I, _D, _L = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_long
#: the kernels, each once: its name here, its C function, and that function's result and argument types
_SIGNATURES = (
    ("MECHANIZATION", "sains_mechanize", _I, [_P] * 7 + [_I, _P]),
    ("SH_SCALAR", "sains_sh_scalar", _I, [_P, _I] + [_D] * 7 + [_P]),
    ("GRAVITY_SAMPLES", "sains_gravity_samples", _I, [_P, _I] + [_P] * 3 + [_D] * 3 + [_P]),
    ("UPDATE_SMALL", "sains_update_small", _I, [_P] * 4 + [_I, _D] + [_P] * 4),
    ("UPDATE_STARS", "sains_update_stars", _I, [_P] * 4 + [_I, _D] + [_P] * 6),
    ("STAR_PREDICTIONS", "sains_star_predictions", None, [_P] * 3 + [_I] + [_P] * 2),
    ("INJECT_RESET", "sains_inject_reset", None, [_P] * 4),
    ("PROPAGATE", "sains_propagate", None, [_P] * 8),
    ("SENSE_STATIC", "sains_sense_static", None, [_I, _P, _D] + [_P] * 5),
    ("IMU_INCREMENTS", "sains_imu_increments", None, [_I] * 2 + [_P] * 5 + [_D] * 3 + [_P] * 4),
    ("APPARENT", "sains_apparent", _I, [_I, _P, _D, _D, _P, _I, _I, _P]),
    ("EPHEMERIS", "sains_ephemeris", _I, [_I, _P, _P, _P, _D, _D, _P, _P]),
    ("STAR_MEASURE", "sains_star_measure", None, [_I, _P, _P, _I, _P, _I, _P, _P, _P]),
    ("FILTER_OUTPUTS", "sains_filter_outputs", _I, [_P, _P, _P, _D, _D, _P, _P]),
    ("STAR_FRAME_SETUP", "sains_star_frame_setup", _I, [_P] * 4 + [_I] + [_P] * 4),
    ("CSV_ROWS", "sains_csv_rows", _L, [_L, _L, _P, ctypes.c_char, ctypes.c_char_p, _I, _P, _L]),
)


def _candidates(choice: str) -> list[Path]:
    """The libraries to try, in turn: the one built for AVX2 first when the baseline library says this
    CPU runs it (and ``SAINS_NATIVE`` is not ``baseline``), then the baseline ones."""
    found = sorted(_HERE.glob("_kernels*.so"))
    wide = [p for p in found if p.name.startswith("_kernels_avx2")]
    base = [p for p in found if p not in wide]
    if choice == "baseline" or not wide:
        return base
    for path in base:
        try:
            if ctypes.CDLL(str(path)).sains_cpu_avx2() == 1:
                return wide + base
        except (OSError, AttributeError):
            continue
    return base


def _load() -> tuple[dict, str]:
    """The library's kernels by name, ready to call, and what was loaded; none, and why, when the
    kernels are off, missing or of another version."""
    choice = os.environ.get("SAINS_NATIVE", "1").strip()
    if choice == "0":
        return {}, "off (SAINS_NATIVE=0): the Python kernels"
    for path in _candidates(choice):
        try:
            lib = ctypes.CDLL(str(path))
            if (lib.sains_native_version() != VERSION or lib.sains_native_state_size() != STATE_SIZE
                    or lib.sains_native_param_size() != PARAM_SIZE or lib.sains_sh_max_degree() != SH_MAX_DEGREE
                    or lib.sains_update_size() != UPDATE_SIZE or lib.sains_update_max_rows() != UPDATE_MAX_ROWS
                    or lib.sains_propagate_size() != PROPAGATE_SIZE or lib.sains_sensing_size() != SENSING_SIZE
                    or lib.sains_apparent_layout(4) != _APPARENT_ROW
                    or lib.sains_update_max_stars() != UPDATE_MAX_STARS
                    or lib.sains_imu_param_size() != IMU_PARAM_SIZE
                    or lib.sains_gravity_samples_size() != GRAVITY_SAMPLES_SIZE
                    or lib.sains_camera_param_size() != CAMERA_PARAM_SIZE
                    or lib.sains_outputs_slots() != OUTPUT_SLOTS or lib.sains_repr_max() != REPR_MAX
                    or lib.sains_star_frame_size() != UPDATE_MAX_STARS * 100 + STAR_FRAME_PARAM_SIZE):
                continue
            kernels = {}
            for name, symbol, restype, argtypes in _SIGNATURES:
                fn = getattr(lib, symbol)
                fn.restype, fn.argtypes = restype, argtypes
                kernels[name] = fn
        except (OSError, AttributeError):
            continue
        layout = (ctypes.c_int * 8)()
        lib.sains_propagate_layout(layout)
        PROPAGATE_LAYOUT.update(zip(("ba", "bg", "xa", "xg", "na", "ng", "dfl", "dgu"), list(layout)))
        star_layout = (ctypes.c_int * 4)()
        lib.sains_star_layout(star_layout)
        STAR_LAYOUT.update(zip(("bs", "xs", "ns", "rot"), list(star_layout)))
        global UPDATE_STARS_WORK
        UPDATE_STARS_WORK = lib.sains_update_stars_work()
        global APPARENT_PROPER_MOTION, APPARENT_PARALLAX, APPARENT_ABERRATION, APPARENT_TURN
        global APPARENT_FRAME, APPARENT_DEFLECTOR, APPARENT_MAX_DEFLECTORS
        (APPARENT_PROPER_MOTION, APPARENT_PARALLAX, APPARENT_ABERRATION, APPARENT_TURN, _, APPARENT_FRAME,
         APPARENT_DEFLECTOR, APPARENT_MAX_DEFLECTORS) = (lib.sains_apparent_layout(i) for i in range(8))
        return kernels, f"compiled ({path.name}, interface {VERSION})"
    return {}, "not built: the Python kernels"


_KERNELS, _STATUS = _load()
(MECHANIZATION, SH_SCALAR, GRAVITY_SAMPLES, UPDATE_SMALL, UPDATE_STARS, STAR_PREDICTIONS, INJECT_RESET, PROPAGATE,
 SENSE_STATIC, IMU_INCREMENTS, APPARENT, EPHEMERIS, STAR_MEASURE, FILTER_OUTPUTS,
 STAR_FRAME_SETUP, CSV_ROWS) = (_KERNELS.get(name) for name, *_ in _SIGNATURES)


def describe() -> str:
    """Which kernels run (the compiled or the Python ones), for the record of a result."""
    return _STATUS
