"""The logger's I2C sensors as register models: the AS5600 joint encoder, LSM9DS1 IMUs and the PCF8523 clock.

Each model turns physical inputs (angle, specific force, rate, field, emulated time) into the part's 256-byte
register image, reads back what the firmware configured, and attaches to an emulated chip's TWI bus. Per rig
slice, after the plant step and before running the chip to the slice's end:

    encoder.update(t_s, phi_rad)
    head_imu.update(t_s, specific_force_m_s2, angular_rate_rad_s, field_gauss)   # body frame, SI units, gauss
    tail_imu.update(t_s, ...)
    rtc.update(t_s)
"""

from hil_sim.plant.sensors.as5600 import AS5600_ADDR, AS5600_COUNTS_PER_REV, As5600
from hil_sim.plant.sensors.lsm9ds1 import (
    AG_ADDR_HIGH,
    AG_ADDR_LOW,
    G0_M_S2,
    M_ADDR_HIGH,
    M_ADDR_LOW,
    MAG_AXES_FROM_AG,
    Lsm9ds1,
    Lsm9ds1AccelGyro,
    Lsm9ds1Magnetometer,
    misalignment,
)
from hil_sim.plant.sensors.pcf8523 import PCF8523_ADDR, Pcf8523

__all__ = [
    "AG_ADDR_HIGH",
    "AG_ADDR_LOW",
    "AS5600_ADDR",
    "AS5600_COUNTS_PER_REV",
    "G0_M_S2",
    "MAG_AXES_FROM_AG",
    "M_ADDR_HIGH",
    "M_ADDR_LOW",
    "PCF8523_ADDR",
    "As5600",
    "Lsm9ds1",
    "Lsm9ds1AccelGyro",
    "Lsm9ds1Magnetometer",
    "Pcf8523",
    "misalignment",
]
