"""FMU slave: the sains `star_sensor` block (see sains.blocks.star_sensor)."""

from sains.blocks import StarSensor
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsStarSensor(SainsSlave):
    block_class = StarSensor
