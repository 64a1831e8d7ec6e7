"""Real lab devices over pyserial, and byte-exact emulators to prove them without hardware.

- :mod:`chembt.devices.ika`: the IKA RET control-visc (NAMUR) as a
  :class:`chembt.backends.base.Hotplate`.
- :mod:`chembt.devices.sartorius`: the Sartorius Entris (SBI) as a
  :class:`chembt.backends.base.Balance`.
- :mod:`chembt.devices.emulators`: NAMUR and SBI servers on a pseudo-terminal, backed by
  any object implementing those device classes (a standalone model or the simulator's
  twin), with fault injection.

The wire formats live in :mod:`chembt.devices.namur` and :mod:`chembt.devices.sbi`, so the
drivers and the emulators share one definition of every byte.
"""

DRIVERS = ("ika", "sartorius")


def open_driver(driver: str, port: str, **options):
    """The driver object for ``driver`` ("ika" or "sartorius") on ``port``, opened."""
    from chembt.errors import InputError

    if driver == "ika":
        from chembt.devices.ika import IkaRetControlVisc

        return IkaRetControlVisc(port, **options)
    if driver == "sartorius":
        from chembt.devices.sartorius import SartoriusEntris

        return SartoriusEntris(port, **options)
    raise InputError(f"unknown driver {driver!r}: expected one of {', '.join(DRIVERS)}")
