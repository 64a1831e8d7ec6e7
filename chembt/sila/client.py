"""Instruments behind SiLA 2 servers as chembt's capabilities, so skills drive them as they drive serial ones.

A layout's device entry with ``sila: {host, port, ca}`` (or ``insecure: true`` on localhost)
opens one of these instead of a serial driver. :class:`SilaTemperatureController`,
:class:`SilaStirrer` and :class:`SilaScale` implement one capability each over the features
chembt's servers carry (``chembt sila serve``); :class:`SilaHotplate` (all three, and the
watchdog) and :class:`SilaBalance` (a scale) are the devices a layout names.

Errors: a setpoint the server refuses (above its device's or vessels' limit) is an
InputError, as the serial driver's refusal is, and the client refuses first what is above
its own layout's limit; a server that answers with DeviceNotAnswering, or no server at
all, is a DeviceError naming the device and the server, as a silent serial port is.
"""

from __future__ import annotations

import collections
import ipaddress
import socket
import threading
from pathlib import Path

import grpc
from sila2.client import SilaClient
from sila2.framework import DefinedExecutionError, SilaConnectionError
from sila2.framework.abc.sila_error import SilaError

from chembt.capabilities import Clock, Device, Reading, Scale, Stirrer, TemperatureController, WallClock
from chembt.errors import DeviceError, InputError
from chembt.sila.server import is_local

KEEPALIVE_FRACTION = 1.0 / 3.0  # of the watchdog's time: how often the client feeds it at most
CALL_TIMEOUT_S = 15.0  # a call's deadline: the server's driver gives up on a silent device within a few seconds
FEATURES = {"hotplate": ("HeaterControl", "Stirrer", "Weighing", "Watchdog"), "balance": ("Weighing",)}


def _address(host: str) -> str:
    """The address to dial: the generated certificate names IP addresses, not host names."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        try:
            return str(socket.getaddrinfo(host, None, socket.AF_INET)[0][4][0])
        except OSError as exc:
            raise DeviceError(f"SiLA 2 server {host}: cannot resolve the name ({exc})") from None


class _CallDetails(
    collections.namedtuple(
        "_CallDetails", ("method", "timeout", "metadata", "credentials", "wait_for_ready", "compression")
    ),
    grpc.ClientCallDetails,
):
    pass


class _Deadline(grpc.UnaryUnaryClientInterceptor):
    """A deadline on every unary call (sila2 sets none): a server that hangs, or a network that drops
    packets, is then an error within ``seconds``, not a run blocked for ever on a heater command."""

    def __init__(self, seconds: float):
        self.seconds = seconds

    def intercept_unary_unary(self, continuation, details, request):
        if details.timeout is None:
            details = _CallDetails(
                details.method,
                self.seconds,
                details.metadata,
                details.credentials,
                getattr(details, "wait_for_ready", None),
                getattr(details, "compression", None),
            )
        return continuation(details, request)


def _with_deadline(client: SilaClient, seconds: float) -> None:
    """Rebuild the client's feature stubs on its channel with a deadline (sila2 builds them on the bare
    channel in its constructor; ``_features``, ``_grpc_module`` and ``_identifier`` are sila2 0.14's)."""
    channel = grpc.intercept_channel(client._channel, _Deadline(seconds))
    for feature in client._features.values():
        feature._grpc_stub = getattr(feature._grpc_module, f"{feature._identifier}Stub")(channel)


class SilaConnection:
    """A SiLA 2 client connected to one instrument's server, whose calls raise chembt's errors."""

    def __init__(
        self,
        device_id: str,
        host: str,
        port: int,
        ca: str | Path | None = None,
        insecure: bool = False,
        label: str = "device",
        call_timeout_s: float = CALL_TIMEOUT_S,
    ):
        self.device_id, self.host, self.port, self.label = device_id, host, int(port), label
        self.where = f"SiLA 2 server {host}:{port}"
        if insecure and not is_local(host):
            raise InputError(f"{device_id}: sila.insecure is allowed only on localhost, not on {host!r}")
        if not insecure and ca is None:
            raise InputError(
                f"{device_id}: sila needs ca (the server's certificate, e.g. the .pem that "
                f"'chembt sila serve' writes) or insecure: true on localhost"
            )
        root = None
        if ca is not None:
            try:
                root = Path(ca).read_bytes()
            except OSError as exc:
                raise InputError(f"{device_id}: sila.ca {ca}: {exc.strerror}") from None
        try:
            self.client = SilaClient(_address(host), self.port, root_certs=root, insecure=insecure)
        except (SilaError, SilaConnectionError, OSError, RuntimeError) as exc:
            raise DeviceError(f"{label} {device_id!r}: no SiLA 2 server answers at {host}:{port} ({exc})") from None
        _with_deadline(self.client, call_timeout_s)
        self.lock = threading.Lock()  # one call at a time, as on a serial link

    def features(self) -> set[str]:
        return {name.split("/")[-2] for name in self.client.SiLAService.ImplementedFeatures.get()}

    def call(self, feature: str, member: str, *args, get: bool = False):
        """``feature.member(*args)`` (``.get()`` for a property), with the server's errors as chembt's."""
        target = getattr(getattr(self.client, feature), member)
        try:
            with self.lock:
                return target.get() if get else target(*args)
        except DefinedExecutionError as exc:
            if exc.identifier == "SetpointRefused":
                raise InputError(f"{self.device_id} via {self.where}: {exc.message}") from None
            raise DeviceError(f"{self.device_id} via {self.where}: {exc.message}") from None
        except SilaConnectionError as exc:
            raise DeviceError(f"{self.label} {self.device_id!r}: {self.where} does not answer ({exc})") from None
        except SilaError as exc:
            raise DeviceError(f"{self.device_id} via {self.where}: {exc}") from None

    def close(self) -> None:
        self.client.close()


class _SilaPart(Device):
    """What the capability classes share: the connection, the clock readings are stamped on, events."""

    connection: SilaConnection
    clock: Clock

    def _reading(self, quantity: str, value: float, unit: str, stable: bool = True, status: str = "ok") -> Reading:
        reading = Reading(value=float(value), unit=unit, stable=stable, stamp=self.clock.now(), status=status)
        self._emit(
            "device_reading",
            quantity=quantity,
            value=float(value),
            unit=unit,
            stable=stable,
            status=status,
            port=self.port,
            stamp=reading.stamp,
        )
        return reading

    def _command(self, feature: str, command: str, *args) -> None:
        self._emit(
            "device_command",
            port=self.port,
            command=f"{feature}.{command}",
            raw=" ".join(map(str, args)),
            stamp=self.clock.now(),
        )
        self.connection.call(feature, command, *args)

    def identify(self) -> str:
        return self.connection.call("DeviceIdentity", "Identity", get=True)

    def close(self) -> None:
        self.connection.close()


class SilaTemperatureController(_SilaPart, TemperatureController):
    """TemperatureController over chembt's HeaterControl feature; refuses above the lower of the
    server's limit and this layout's (``max_temperature_c``) before sending anything."""

    def set_temperature(self, celsius: float) -> None:
        if float(celsius) > self.max_temperature_c:
            raise InputError(
                f"{self.device_id} via {self.connection.where}: temperature setpoint {float(celsius):g} "
                f"is above {self.max_temperature_c:g} (the plate's or vessel's max_temperature_c)"
            )
        self._command("HeaterControl", "SetTargetTemperature", float(celsius))

    def start_heater(self) -> None:
        self._command("HeaterControl", "StartHeater")

    def stop_heater(self) -> None:
        self._command("HeaterControl", "StopHeater")

    def read_probe_temperature(self) -> Reading:
        return self._reading(
            "probe_temperature", self.connection.call("HeaterControl", "ProbeTemperature", get=True), "°C"
        )

    def read_plate_temperature(self) -> Reading:
        return self._reading(
            "plate_temperature", self.connection.call("HeaterControl", "PlateTemperature", get=True), "°C"
        )


class SilaStirrer(_SilaPart, Stirrer):
    """Stirrer over chembt's Stirrer feature."""

    def set_stir_speed(self, rpm: float) -> None:
        self._command("Stirrer", "SetStirSpeed", float(rpm))

    def start_stirrer(self) -> None:
        self._command("Stirrer", "StartStirrer")

    def stop_stirrer(self) -> None:
        self._command("Stirrer", "StopStirrer")

    def read_stir_speed(self) -> Reading:
        return self._reading("stir_speed", self.connection.call("Stirrer", "StirSpeed", get=True), "rpm")


class SilaScale(_SilaPart, Scale):
    """Scale over chembt's Weighing feature: the reading with its stable flag and status."""

    def read_weight(self) -> Reading:
        weight, stable, status = self.connection.call("Weighing", "ReadWeight")
        return self._reading("weight", weight, "g", stable=bool(stable), status=str(status))

    def tare(self) -> None:
        self._command("Weighing", "Tare")


class SilaHotplate(SilaTemperatureController, SilaStirrer, SilaScale):
    """A hotplate-stirrer-scale behind a SiLA 2 server; ``keepalive`` feeds the device's watchdog
    through the server (so a client that goes away leaves the device to switch itself off)."""

    label = "hotplate"

    def __init__(
        self,
        connection: SilaConnection,
        max_temperature_c: float | None = None,
        clock: Clock | None = None,
        on_event=None,
    ):
        _open(self, connection, clock, on_event)
        served = float(connection.call("HeaterControl", "MaxTemperature", get=True))
        self.max_temperature_c = min(served, max_temperature_c) if max_temperature_c is not None else served
        self.resolution_g = float(connection.call("Weighing", "Resolution", get=True))
        self.profile = str(connection.call("Weighing", "Profile", get=True))
        self.watchdog_s = int(connection.call("Watchdog", "WatchdogTimeout", get=True))
        self._fed_at = self.clock.now()

    def _command(self, feature: str, command: str, *args) -> None:
        super()._command(feature, command, *args)
        self._fed_at = self.clock.now()

    def keepalive(self) -> None:
        """Every third of the watchdog's time on the run's clock, ask the server to feed it."""
        if self.clock.now() - self._fed_at > self.watchdog_s * KEEPALIVE_FRACTION:
            self._command("Watchdog", "Keepalive")


class SilaBalance(SilaScale):
    """A balance behind a SiLA 2 server."""

    label = "balance"

    def __init__(self, connection: SilaConnection, clock: Clock | None = None, on_event=None):
        _open(self, connection, clock, on_event)
        self.resolution_g = float(connection.call("Weighing", "Resolution", get=True))
        self.profile = str(connection.call("Weighing", "Profile", get=True))

    def read(self) -> Reading:
        """One reading, by the name SartoriusEntris gives it (PolledBalance polls ``read``)."""
        return self.read_weight()


def _open(part: _SilaPart, connection: SilaConnection, clock: Clock | None, on_event) -> None:
    """Fill in what every SiLA part has, after checking the server carries its features."""
    missing = set(FEATURES[part.label]) - connection.features()
    if missing:
        connection.close()
        raise DeviceError(
            f"{part.label} {connection.device_id!r}: {connection.where} lacks the features "
            f"{', '.join(sorted(missing))} (is it a chembt sila server for a {part.label}?)"
        )
    part.connection = connection
    part.device_id = connection.device_id
    part.port = f"sila://{connection.host}:{connection.port}"
    part.clock = clock or WallClock()
    part.on_event = on_event


def open_sila_device(
    device_id: str,
    model: str,
    host: str,
    port: int,
    ca=None,
    insecure: bool = False,
    max_temperature_c: float | None = None,
    clock: Clock | None = None,
    on_event=None,
):
    """The SiLA 2 client for a layout's device entry: a hotplate for the IKA model, else a balance."""
    if model == "ika_ret_control_visc":
        return SilaHotplate(
            SilaConnection(device_id, host, port, ca, insecure, "hotplate"), max_temperature_c, clock, on_event
        )
    return SilaBalance(SilaConnection(device_id, host, port, ca, insecure, "balance"), clock, on_event)
