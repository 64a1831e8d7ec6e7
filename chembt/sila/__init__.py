"""chembt's instruments as SiLA 2 servers, and SiLA 2 instruments in chembt (the ``sila2`` package).

- :mod:`chembt.sila.server`: one server per instrument around its chembt driver
  (``chembt sila serve LAB.yaml``);
- :mod:`chembt.sila.client`: the capability interfaces (TemperatureController, Stirrer,
  Scale) over a SiLA 2 server, for a layout's device entry with ``sila: {host, port}``;
- :mod:`chembt.sila.fdl`: the feature definitions, shipped in chembt/sila/features.

Only the ``sila`` command and layouts that name a SiLA 2 server import this package.
"""
