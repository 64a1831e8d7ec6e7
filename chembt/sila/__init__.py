"""chembt's instruments as SiLA 2 servers, and SiLA 2 instruments in chembt (the ``sila2`` package).

- :mod:`chembt.sila.server`: one server per instrument around its chembt driver
  (``chembt sila serve LAB.yaml``);
- :mod:`chembt.sila.client`: the capability interfaces (TemperatureController, Stirrer,
  Scale) over a SiLA 2 server, for a layout's device entry with ``sila: {host, port}``;
- :mod:`chembt.sila.fdl`: the feature definitions, shipped in chembt/sila/features.

Only the ``sila`` command and layouts that name a SiLA 2 server import this package.
"""

import os
import sys

from chembt.errors import ChembtError

# sila2 compiles its protocol files at run time and needs protobuf's pure-Python implementation, chosen when
# protobuf is first imported (sila2 sets it, if it comes first). A process that imported protobuf before (Ray
# does) would fail deep in sila2 with "duplicate file name SiLAFramework.proto": say so plainly instead.
if "google.protobuf" in sys.modules:
    from google.protobuf.internal import api_implementation

    if api_implementation.Type() != "python":
        raise ChembtError(
            "SiLA 2 needs protobuf's pure-Python implementation, but protobuf was imported before "
            "sila2 (by Ray?): set PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION=python before starting"
        )
os.environ.setdefault("PROTOCOL_BUFFERS_PYTHON_IMPLEMENTATION", "python")
