"""Mars and the Moon as frozen values passed to pure functions.

A :class:`Body` bundles what the navigation models need of a planet: its
GM, its reference ellipsoid, its IAU rotation model (read from a NAIF text
PCK, so that the IAU 2000, 2009 and 2015 models can be swapped) and the
names of its gravity fields.  Nothing about a body is a module global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .errors import SainsInputError
from .kernels import read_text_kernel, resolve_kernel
from .rotation import RotationModel, load_rotation_model

__all__ = ["Body", "get_body", "BODY_NAMES"]

# GM values come from the header of each body's default gravity field, so that
# the degree-0 term of the field and the body agree exactly.
_BODY_FACTS = {
    "mars": dict(
        naif_id=499,
        gm_m3ps2=42828.37285418775e9,  # GMM-3 header (Genova et al. 2016), km^3/s^2 -> m^3/s^2
        mean_radius_km=3389.50,  # IAU WGCCRE 2015 (Archinal et al. 2018), mean radius
        default_gravity="gmm3",
    ),
    "moon": dict(
        naif_id=301,
        gm_m3ps2=4902.8001218467998e9,  # GRGM1200L header (Goossens et al. 2021), km^3/s^2 -> m^3/s^2
        mean_radius_km=1737.4,  # IAU WGCCRE 2015 (Archinal et al. 2018), mean radius
        default_gravity="grgm1200l",
    ),
}
BODY_NAMES = tuple(_BODY_FACTS)
#: a kernel's radii may differ from the IAU mean radius by this fraction (real ellipsoids: Mars 0.6 %)
RADIUS_TOLERANCE = 0.05


@dataclass(frozen=True)
class Body:
    """A planet or moon: constants, ellipsoid and rotation model."""

    name: str
    naif_id: int
    gm_m3ps2: float
    a_m: float  #: equatorial radius of the reference ellipsoid
    b_m: float  #: polar radius of the reference ellipsoid
    rotation: RotationModel
    default_gravity: str  #: key of the default spherical-harmonic field

    @property
    def e2(self) -> float:
        """First eccentricity squared, ``(a^2 - b^2) / a^2`` (paper eq. 15 squared)."""
        return (self.a_m**2 - self.b_m**2) / self.a_m**2

    @property
    def flattening(self) -> float:
        """``(a - b) / a``."""
        return (self.a_m - self.b_m) / self.a_m

    @property
    def omega_radps(self) -> float:
        """Mean sidereal rotation rate (the linear term of W), rad/s."""
        return self.rotation.spin_rate_radps

    @property
    def model(self) -> str:
        """The rotation model in use, named for the record of every result."""
        return self.rotation.model

    def describe(self) -> dict:
        """A JSON-ready record of the constants in use."""
        return {
            "body": self.name,
            "naif_id": self.naif_id,
            "gm_m3ps2": self.gm_m3ps2,
            "a_m": self.a_m,
            "b_m": self.b_m,
            "omega_radps": self.omega_radps,
            "rotation_model": self.model,
            "pck": self.rotation.source,
        }


@lru_cache(maxsize=32)
def _get_body(name: str, pck: str) -> Body:
    facts = _BODY_FACTS[name]
    path = resolve_kernel(pck)
    kv = read_text_kernel(path)
    key = f"BODY{facts['naif_id']}_RADII"
    radii = kv.get(key)
    if not radii or len(radii) != 3 or not all(isinstance(r, float) for r in radii):
        raise SainsInputError("kernel file", str(pck), f"must define {key} as three numbers")
    r0 = facts["mean_radius_km"]
    if not all(math.isfinite(r) and abs(r / r0 - 1.0) <= RADIUS_TOLERANCE for r in radii) or radii[2] > radii[0]:
        raise SainsInputError(f"kernel file {pck}: {key}", list(radii),
                              f"must be {name}'s radii in km (within {RADIUS_TOLERANCE:.0%} of its mean radius "
                              f"{r0:g} km; polar at most equatorial)")
    rot = load_rotation_model(facts["naif_id"], path)
    return Body(name, facts["naif_id"], facts["gm_m3ps2"], radii[0] * 1e3, radii[2] * 1e3, rot,
                facts["default_gravity"])


def get_body(name: str, pck: str | Path = "pck00008.tpc") -> Body:
    """Mars or the Moon with the rotation model of the given NAIF PCK.

    ``pck`` is a file name shipped with sains (``pck00008.tpc`` = IAU 2000,
    the paper's model; ``pck00010.tpc`` = IAU 2009; ``pck00011.tpc`` =
    IAU 2015) or a path to any NAIF text PCK.
    """
    key = str(name).strip().lower() if isinstance(name, str) else name
    if key not in _BODY_FACTS:
        raise SainsInputError("body", name, "allowed values are " + ", ".join(BODY_NAMES))
    if str(pck) == "moon_de421":  # sains.orientation.DE421_MOON_PCK: the DE421 lunar orientation
        if key != "moon":
            raise SainsInputError("pck", str(pck), "is the Moon's DE421 orientation, not a model of " + key)
        return _moon_de421()
    return _get_body(key, str(pck))


@lru_cache(maxsize=None)
def _moon_de421() -> Body:
    """The Moon with its constants from pck00011 and its orientation from DE421 (mean-Earth)."""
    import dataclasses

    from .lunar_orientation import DE421MoonRotation

    base = _get_body("moon", "pck00011.tpc")
    return dataclasses.replace(base, rotation=DE421MoonRotation(base.rotation))
