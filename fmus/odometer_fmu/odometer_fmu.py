"""FMU slave: the sains `odometer` block (see sains.blocks.odometer)."""

from sains.blocks import Odometer
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsOdometer(SainsSlave):
    block_class = Odometer
