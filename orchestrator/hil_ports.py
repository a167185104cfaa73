"""The hardware-in-the-loop streams' ports (:mod:`orchestrator.hil`, :mod:`orchestrator.rig`).

One UDP port per sensor from the base port, the filter's navigation output after them.  A module of
constants alone, so that the command line's parser can name the default without importing the
hardware-in-the-loop code (numpy and the blocks): the run's figure helper starts before those imports.
"""

__all__ = ["PORT_OFFSETS", "NAV_OFFSET", "DEFAULT_LISTEN"]

PORT_OFFSETS = {"imu": 0, "star_sensor": 1, "altimeter": 2, "odometer": 3}  #: a sensor's port above the base
NAV_OFFSET = 4  #: the navigation output's port above the base
DEFAULT_LISTEN = "127.0.0.1:47100"  #: where the filter listens by default
