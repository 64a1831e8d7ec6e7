"""Real lab devices over pyserial, and byte-exact emulators to prove them without hardware.

- :mod:`chembt.devices.ika`: the IKA RET control-visc (NAMUR): a TemperatureController,
  Stirrer and Scale (:mod:`chembt.capabilities`).
- :mod:`chembt.devices.sartorius`: the Sartorius Entris (SBI): a Scale.
- :mod:`chembt.devices.dynamixel`: panda8's wrist servo; :mod:`chembt.devices.franka`: the
  Panda and its hand through franky; :mod:`chembt.devices.opencv_camera`: a camera through OpenCV.
- :mod:`chembt.devices.emulators`: NAMUR and SBI servers on a pseudo-terminal, backed by
  any object with those capabilities (a standalone model or the simulator's twin), with
  fault injection.

The wire formats live in :mod:`chembt.devices.namur` and :mod:`chembt.devices.sbi`, so the
drivers and the emulators share one definition of every byte. Nothing here imports the
backends, the lab layout or the simulator: they import this.
"""

from chembt.devices.ika import IkaRetControlVisc
from chembt.devices.sartorius import SartoriusEntris
from chembt.errors import InputError

DRIVERS = {"ika": IkaRetControlVisc, "sartorius": SartoriusEntris}


def open_driver(driver: str, port: str, **options):
    """The driver object for ``driver`` ("ika" or "sartorius") on ``port``, opened."""
    if driver not in DRIVERS:
        raise InputError(f"unknown driver {driver!r}: expected one of {', '.join(DRIVERS)}")
    return DRIVERS[driver](port, **options)
