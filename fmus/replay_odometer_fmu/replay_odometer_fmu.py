"""FMU slave: replay of the `odometer` outputs from a sensor log (see sains.blocks.replay)."""

from sains.blocks.replay import ReplayOdometer
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsReplayOdometer(SainsSlave):
    block_class = ReplayOdometer
