"""Drivers served on SiLA 2 servers in this process and reached back through SiLA 2 clients.

What the simulator does with ``devices_over_sila`` (driver -> serial -> emulator -> twin, with
SiLA 2 in front: the run's skills talk to the clients), and what tools/bench_sila.py measures.
TLS as everywhere: each server's generated certificate is written to a temporary folder the
clients trust.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from chembt.sila.client import open_sila_device
from chembt.sila.server import ServedDevice, free_port, serve_drivers


def serve_locally(
    drivers: dict, models: dict[str, str], clock=None, host: str = "127.0.0.1", insecure: bool = False
) -> tuple[dict, list[ServedDevice], Callable[[], None]]:
    """``(clients by device id, servers, stop)``: one server per driver on free localhost ports;
    ``stop()`` stops the servers and closes the drivers (the clients close themselves)."""
    cert_dir = None if insecure else Path(tempfile.mkdtemp(prefix="chembt-sila-"))
    served = []
    for device_id, driver in drivers.items():
        served += serve_drivers(
            {device_id: driver}, models, host, free_port(host), insecure=insecure, cert_dir=cert_dir
        )
    clients = {
        s.device_id: open_sila_device(s.device_id, s.model, host, s.port, s.ca_path, insecure, clock=clock)
        for s in served
    }

    def stop() -> None:
        for server in served:
            server.stop()
        for driver in drivers.values():
            driver.close()
        if cert_dir is not None:
            shutil.rmtree(cert_dir, ignore_errors=True)

    return clients, served, stop
