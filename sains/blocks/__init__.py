"""The co-simulation blocks: vehicle truth, IMU, star camera, altimeter, odometer, EKF.

Each is a :class:`sains.block.Block`; ``BLOCKS`` maps the component names used
in the system description to their classes.
"""

from .altimeter import Altimeter
from .ekf import SainsEkfBlock
from .imu import Imu
from .odometer import Odometer
from .star_sensor import StarSensor
from .vehicle import Vehicle

BLOCKS = {
    "vehicle": Vehicle,
    "imu": Imu,
    "star_sensor": StarSensor,
    "altimeter": Altimeter,
    "odometer": Odometer,
    "ekf": SainsEkfBlock,
}

__all__ = ["BLOCKS", "Vehicle", "Imu", "StarSensor", "Altimeter", "Odometer", "SainsEkfBlock"]
