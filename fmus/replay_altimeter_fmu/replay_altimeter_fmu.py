"""FMU slave: replay of the `altimeter` outputs from a sensor log (see sains.blocks.replay)."""

from sains.blocks.replay import ReplayAltimeter
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsReplayAltimeter(SainsSlave):
    block_class = ReplayAltimeter
