"""The Sartorius Entris precision balance over SBI and pyserial.

Port settings differ between balances and are set in the balance's menu, so they come
from the lab layout (``devices.<id>.serial``); :data:`chembt.devices.sbi.SETTINGS` is only
the default. Tare and zero get no reply: the next print line tells whether they worked.
"""

from __future__ import annotations

from chembt.capabilities import Clock, Device, Reading, Scale
from chembt.devices import sbi
from chembt.devices.serial_link import SerialDriver
from chembt.devices.settings import SerialSettings


class SartoriusEntris(SerialDriver, Device, Scale):
    """Driver for one Sartorius Entris (or BCE/BCA with SBI) on ``port``: a Scale (0.01 g)."""

    model = "sartorius_entris"
    label = "balance"
    resolution_g = 0.01
    profile = "balance"

    def __init__(
        self,
        port: str,
        settings: SerialSettings | None = None,
        device_id: str = "balance",
        clock: Clock | None = None,
        on_event=None,
        serial_factory=None,
    ):
        self.device_id = device_id
        self._open(port, settings or sbi.SETTINGS, f"Sartorius balance '{device_id}'", clock, on_event, serial_factory)

    def _ask(self, name: str, parse):
        return self.link.transact(sbi.command(name), f"ESC {sbi.COMMANDS[name].decode()}", parse)

    def _tell(self, name: str) -> None:
        self.link.send(sbi.command(name), f"ESC {sbi.COMMANDS[name].decode()}")

    def identity(self) -> dict:
        """Model, serial number and software version as the balance reports them."""
        return {
            "model": self._ask("model", sbi.parse_text),
            "serial": self._ask("serial", sbi.parse_text),
            "software": self._ask("software", sbi.parse_text),
        }

    def identify(self) -> str:
        ident = self.identity()
        return f"{ident['model']} s/n {ident['serial']} sw {ident['software']}"

    def read(self) -> Reading:
        """One print line: the weight, ``stable`` False while settling, status for High/Low/Err."""
        line: sbi.BalanceLine = self._ask("print", sbi.parse_reading)
        reading = Reading(
            value=line.value, unit=line.unit or "g", stable=line.stable, stamp=self._now(), status=line.status
        )
        self._emit(
            "device_reading",
            quantity="weight",
            value=line.value,
            unit=reading.unit,
            stable=line.stable,
            status=line.status,
            identifier=line.identifier,
        )
        return reading

    def read_weight(self) -> Reading:
        """The Scale reading: one print line."""
        return self.read()

    def tare(self) -> None:
        self._tell("tare")

    def zero(self) -> None:
        self._tell("zero")

    def tare_and_zero(self) -> None:
        self._tell("tare_zero")
