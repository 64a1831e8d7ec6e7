"""One SiLA 2 server per instrument, around chembt's own driver for it.

Each server carries SiLAService (the sila2 package adds it), the standard's
``TemperatureController`` where the device heats, and chembt's features for the rest (see
:mod:`chembt.sila.fdl`). Every call goes through the driver, so the driver's own safety
holds for SiLA 2 clients too: a setpoint above the device's or its vessels' limit (the lab
layout's ``max_temperature``) is refused before anything is sent, and the IKA's watchdog is
armed before its heater or motor starts.

A device that stops answering is a SiLA 2 execution error naming the device and its port
(``DeviceNotAnswering``), never a dead server: the next call tries the link again.

TLS by default, with a self-signed certificate generated at start (the sila2 package's
generator: the server's UUID in the certificate, as the standard has it); its PEM goes to
``cert_dir/<device id>.pem`` for clients to trust. ``insecure`` is for localhost only.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from queue import Queue

from sila2.framework import DefinedExecutionError, UndefinedExecutionError
from sila2.server import FeatureImplementationBase, SilaServer
from sila2.server.encryption import generate_self_signed_certificate

from chembt import __version__
from chembt.capabilities import Scale, Stirrer, TemperatureController
from chembt.errors import ChembtError, InputError
from chembt.sila.fdl import feature

KELVIN_OFFSET = 273.15
CONTROL_TOLERANCE_C = 1.0  # ControlTemperature is done when the probe is this close to its target
CONTROL_POLL_S = 1.0
SERVER_TYPES = {"ika_ret_control_visc": "IkaRetControlVisc", "sartorius_entris": "SartoriusEntris"}


def is_local(host: str) -> bool:
    """True for a loopback name or address (where ``insecure`` is allowed)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(info[4][0]).is_loopback for info in socket.getaddrinfo(host, None))
        except OSError:
            return False


class DeviceAccess:
    """One instrument's driver behind a lock (gRPC serves calls on many threads), and what its
    errors become in SiLA 2."""

    def __init__(self, driver, model: str):
        self.driver = driver
        self.model = model
        self.lock = threading.RLock()
        self.where = f"{getattr(driver, 'label', 'device')} {driver.device_id!r} (port {driver.port})"

    @contextmanager
    def call(self, fdl):
        """Run a driver call; a refused value or a silent device becomes the feature's error."""
        errors = fdl.defined_execution_errors
        with self.lock:
            try:
                yield self.driver
            except InputError as exc:
                refused = "; ".join(d.message for d in exc.diagnostics)  # the driver's words, without "<input>:"
                if "SetpointRefused" in errors:
                    raise DefinedExecutionError(errors["SetpointRefused"], refused) from None
                raise UndefinedExecutionError(f"{self.where}: refused: {refused}") from None
            except ChembtError as exc:
                message = f"{self.where} is not answering: {exc}"
                if "DeviceNotAnswering" in errors:
                    raise DefinedExecutionError(errors["DeviceNotAnswering"], message) from None
                raise UndefinedExecutionError(message) from None


class _Implementation(FeatureImplementationBase):
    """A feature's implementation over one device; ``name`` is the FDL file it implements."""

    name = ""

    def __init__(self, server: SilaServer, access: DeviceAccess):
        super().__init__(server)
        self.access = access
        self.fdl = feature(self.name)

    def _do(self, method: str, *args):
        with self.access.call(self.fdl) as driver:
            return getattr(driver, method)(*args)


class IdentityImpl(_Implementation):
    name = "DeviceIdentity"

    def get_Identity(self, *, metadata):
        return self._do("identify")

    def get_Model(self, *, metadata):
        return self.access.model

    def get_DeviceId(self, *, metadata):
        return self.access.driver.device_id

    def get_Port(self, *, metadata):
        return str(self.access.driver.port)


class HeaterImpl(_Implementation):
    name = "HeaterControl"

    def __init__(self, server, access, on_probe):
        super().__init__(server, access)
        self.on_probe = on_probe

    def SetTargetTemperature(self, TargetTemperature, *, metadata):
        self._do("set_temperature", float(TargetTemperature))

    def StartHeater(self, *, metadata):
        self._do("start_heater")

    def StopHeater(self, *, metadata):
        self._do("stop_heater")

    def get_ProbeTemperature(self, *, metadata):
        value = self._do("read_probe_temperature").value
        self.on_probe(value)
        return value

    def get_PlateTemperature(self, *, metadata):
        return self._do("read_plate_temperature").value

    def get_MaxTemperature(self, *, metadata):
        return float(self.access.driver.max_temperature_c)


class TemperatureControllerImpl(_Implementation):
    """The standard's feature: ControlTemperature sets the target, switches the heater on and
    finishes when the probe is within 1 °C of it; CurrentTemperature is the probe, in kelvin,
    published whenever any call reads the probe (the server adds no traffic of its own, so
    the IKA's watchdog still trips when no client talks to the device)."""

    name = "TemperatureController"

    def __init__(self, server, access):
        super().__init__(server, access)
        self._CurrentTemperature_producer_queue = Queue()
        self._generation = 0
        self._running = False

    def start(self) -> None:
        super().start()
        self._running = True

    def stop(self) -> None:
        self._running = False
        super().stop()

    def CurrentTemperature_on_subscription(self, *, metadata):
        """A new subscriber: read the probe once so it starts from a current value; None: the
        property's one shared queue."""
        try:
            self._read()
        except (DefinedExecutionError, UndefinedExecutionError) as exc:
            self._CurrentTemperature_producer_queue.put(exc)
        return None

    def publish(self, celsius: float) -> None:
        self._CurrentTemperature_producer_queue.put(float(celsius) + KELVIN_OFFSET)

    def _read(self) -> float:
        value = self._do("read_probe_temperature").value
        self.publish(value)
        return value

    def ControlTemperature(self, TargetTemperature, *, metadata, instance):
        errors = self.fdl.defined_execution_errors
        target = float(TargetTemperature) - KELVIN_OFFSET
        limit = float(self.access.driver.max_temperature_c)
        if target > limit:
            raise DefinedExecutionError(
                errors["TemperatureNotReachable"],
                f"{self.access.where}: {target:.1f} °C is above the limit {limit:g} °C "
                f"of the device and the vessels on it; nothing was sent",
            )
        with self.access.lock:  # gRPC threads: the latest command's number, taken atomically
            self._generation += 1
            mine = self._generation
        instance.begin_execution()
        with self.access.call(self.fdl) as driver:
            driver.set_temperature(target)
            driver.start_heater()
        start = self._read()
        while self._running:
            if self._generation != mine:
                raise DefinedExecutionError(
                    errors["ControlInterrupted"], f"{self.access.where}: a later ControlTemperature took over"
                )
            now = self._read()
            if abs(now - target) <= CONTROL_TOLERANCE_C:
                instance.progress = 1.0
                return None
            span = target - start
            instance.progress = min(max((now - start) / span, 0.0), 0.99) if abs(span) > 1e-9 else 0.0
            time.sleep(CONTROL_POLL_S)
        raise UndefinedExecutionError(f"{self.access.where}: the server stopped before the target was reached")


class StirrerImpl(_Implementation):
    name = "Stirrer"

    def SetStirSpeed(self, Speed, *, metadata):
        self._do("set_stir_speed", float(Speed))

    def StartStirrer(self, *, metadata):
        self._do("start_stirrer")

    def StopStirrer(self, *, metadata):
        self._do("stop_stirrer")

    def get_StirSpeed(self, *, metadata):
        return self._do("read_stir_speed").value


class WeighingImpl(_Implementation):
    name = "Weighing"

    def ReadWeight(self, *, metadata):
        reading = self._do("read_weight")
        return float(reading.value), bool(reading.stable), str(reading.status)

    def Tare(self, *, metadata):
        self._do("tare")

    def get_Resolution(self, *, metadata):
        return float(self.access.driver.resolution_g)

    def get_Profile(self, *, metadata):
        return str(self.access.driver.profile)


class WatchdogImpl(_Implementation):
    name = "Watchdog"

    def ArmWatchdog(self, Timeout, Mode, SafeTemperature, SafeSpeed, *, metadata):
        self._do("arm_watchdog", int(Timeout), int(Mode), float(SafeTemperature), float(SafeSpeed))

    def Keepalive(self, *, metadata):
        self._do("keepalive")

    def ResetDevice(self, *, metadata):
        self._do("reset")

    def get_Armed(self, *, metadata):
        return bool(self.access.driver.watchdog_armed)

    def get_WatchdogTimeout(self, *, metadata):
        return int(self.access.driver.watchdog_s)


def implementations(server: SilaServer, access: DeviceAccess) -> list[_Implementation]:
    """The features ``access.driver`` has, by capability."""
    driver = access.driver
    found: list[_Implementation] = [IdentityImpl(server, access)]
    if isinstance(driver, TemperatureController):
        standard = TemperatureControllerImpl(server, access)
        found += [standard, HeaterImpl(server, access, standard.publish)]
    if isinstance(driver, Stirrer):
        found.append(StirrerImpl(server, access))
    if isinstance(driver, Scale):
        found.append(WeighingImpl(server, access))
    if hasattr(driver, "arm_watchdog"):
        found.append(WatchdogImpl(server, access))
    return found


@dataclass
class ServedDevice:
    """A running server: where it listens, the certificate to trust (None when insecure)."""

    device_id: str
    model: str
    host: str
    port: int
    server: SilaServer
    access: DeviceAccess
    ca_path: Path | None
    features: list[str] = field(default_factory=list)

    @property
    def secure(self) -> bool:
        return self.ca_path is not None

    def describe(self) -> str:
        how = f"TLS, trust {self.ca_path}" if self.secure else "insecure"
        return (
            f"{self.device_id} ({self.model} on {self.access.driver.port}): SiLA 2 server on "
            f"{self.host}:{self.port} ({how}); features {', '.join(self.features)}"
        )

    def stop(self) -> None:
        if self.server.running:
            self.server.stop(grace_period=0.5)


def quiet_logs(served: list[_Implementation], level: int = logging.CRITICAL) -> None:
    """sila2 logs every error it returns to a client with its traceback (its servicers log under the
    feature's identifier); the client gets the error, the server's terminal needs no traceback."""
    for name in ["sila2", *(implementation.name for implementation in served)]:
        logging.getLogger(name).setLevel(level)


def check_port_free(host: str, port: int, device_id: str) -> None:
    """gRPC binds with SO_REUSEPORT, so a second server on a taken port would silently share it:
    bind a plain socket first and refuse a taken port (or an unknown host) as bad input."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as probe:
            probe.bind(address)
    except OSError as exc:
        raise InputError(
            f"cannot serve {device_id!r} on {host}:{port}: {exc.strerror or exc} (another server on that port?)"
        ) from None


def serve_driver(
    driver,
    model: str,
    host: str,
    port: int,
    *,
    insecure: bool = False,
    cert_dir: Path | None = None,
    discovery: bool = False,
    verbose: bool = False,
) -> ServedDevice:
    """Start a SiLA 2 server for ``driver`` on ``host:port``; bad input is an InputError."""
    if insecure and not is_local(host):
        raise InputError(
            f"--insecure is allowed only on localhost, not on {host!r}: SiLA 2 servers on a network use TLS"
        )
    if not 0 < port < 65536:
        raise InputError(f"port {port} for {driver.device_id!r} is not a TCP port (1 to 65535)")
    check_port_free(host, port, driver.device_id)
    server = SilaServer(
        server_name=f"chembt {driver.device_id}"[:255],
        server_type=SERVER_TYPES.get(model, "ChembtDevice"),
        server_description=f"chembt's {getattr(driver, 'label', 'device')} {driver.device_id!r} "
        f"({model}) on {driver.port}",
        server_version=__version__,
        server_vendor_url="https://github.com/chembt/chembt",
        max_grpc_workers=8,
        max_child_task_workers=8,
    )
    access = DeviceAccess(driver, model)
    served = implementations(server, access)
    quiet_logs(served, logging.INFO if verbose else logging.CRITICAL)
    for implementation in served:
        server.set_feature_implementation(implementation.fdl, implementation)
    ca_path = None
    try:
        if insecure:
            server.start_insecure(host, port, enable_discovery=discovery)
        else:
            key, cert = generate_self_signed_certificate(server.server_uuid, host)
            directory = Path(cert_dir) if cert_dir is not None else Path.cwd()
            directory.mkdir(parents=True, exist_ok=True)
            ca_path = directory / f"{driver.device_id}.pem"
            ca_path.write_bytes(cert)
            server.start(host, port, private_key=key, cert_chain=cert, enable_discovery=discovery)
    except RuntimeError as exc:  # grpc: "Failed to bind to address"
        raise InputError(f"cannot serve {driver.device_id!r} on {host}:{port}: {exc} (port in use?)") from None
    except OSError as exc:
        raise InputError(f"cannot serve {driver.device_id!r} on {host}:{port}: {exc}") from None
    return ServedDevice(
        driver.device_id,
        model,
        host,
        port,
        server,
        access,
        ca_path,
        [implementation.fdl.fully_qualified_identifier for implementation in served],
    )


def serve_drivers(drivers: dict, models: dict[str, str], host: str, first_port: int, **options) -> list[ServedDevice]:
    """One server per driver on consecutive ports from ``first_port``; all stopped if one fails."""
    started: list[ServedDevice] = []
    try:
        for offset, (device_id, driver) in enumerate(drivers.items()):
            started.append(serve_driver(driver, models[device_id], host, first_port + offset, **options))
    except BaseException:
        for served in started:
            served.stop()
        raise
    return started


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on now (for tests and the simulator's in-process servers)."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]
