"""FMU slave: the sains `vehicle` block (see sains.blocks.vehicle)."""

from sains.blocks import Vehicle
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsVehicle(SainsSlave):
    block_class = Vehicle
