"""FMU slave: the sains `altimeter` block (see sains.blocks.altimeter)."""

from sains.blocks import Altimeter
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsAltimeter(SainsSlave):
    block_class = Altimeter
