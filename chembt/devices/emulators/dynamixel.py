"""A byte-exact Dynamixel XM540-W150: Protocol 2.0 packets in, status packets out, a servo model behind.

Like the IKA and Sartorius emulators this is the device's firmware (control table, error
bytes, EEPROM entries locked while the torque is on, goals beyond the limits refused with
Data Limit Error, CRC checked, hardware errors that switch the torque off until REBOOT)
over a model of its physics (:class:`ServoModel`), served by
:class:`chembt.devices.emulators.pty.PtyServer` with the same fault injection. Command
names for fault rules: ``PING``, ``REBOOT``, ``READ_<address>``, ``WRITE_<address>``
(``drop:WRITE_116:after=3`` loses the fourth goal position's status).

Not modelled: Drive Mode's reverse and time-based-profile bits (stored, no effect; the
driver always sets Drive Mode 0), Status Return Level and Return Delay Time (every
instruction to this ID is answered at once), current, PWM and extended-position modes, and
a load on the horn (with the torque off it stands still).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from chembt.devices import dynamixel as dxl

TICKS_PER_S_PER_VELOCITY_UNIT = dxl.RPM_PER_VELOCITY_UNIT / 60.0 * dxl.TICKS_PER_TURN  # 15.6
TICKS_PER_S2_PER_ACCELERATION_UNIT = dxl.REV_MIN2_PER_ACCELERATION_UNIT / 3600.0 * dxl.TICKS_PER_TURN  # 244


class ServoModel:
    """The servo's motion, integrated lazily on its clock in 1 ms steps.

    Position mode: a trapezoidal profile toward Goal Position, at most Profile Velocity and
    Profile Acceleration (0 means the motor's own: its no-load speed, 53 rpm at 12 V, and an
    acceleration it reaches in about 20 ms), recomputed from the present velocity whenever
    the goal changes, as the firmware does. Velocity mode: Goal Velocity reached at Profile
    Acceleration, position unbounded. Torque off: the horn stands (no load turns it here).
    """

    NO_LOAD_TICKS_PER_S = 53.0 / 60.0 * dxl.TICKS_PER_TURN
    MOTOR_TICKS_PER_S2 = NO_LOAD_TICKS_PER_S / 0.02
    STEP_S = 0.001

    def __init__(self, clock: Callable[[], float] = time.monotonic, position_ticks: float = 2048.0):
        self._clock = clock
        self._t = clock()
        self.position = float(position_ticks)  # ticks
        self.velocity = 0.0  # ticks/s
        self.torque = False
        self.mode = dxl.POSITION_MODE
        self.goal_position = int(round(position_ticks))
        self.goal_velocity = 0  # 0.229 rpm units
        self.profile_velocity = 0
        self.profile_acceleration = 0

    def _limits(self) -> tuple[float, float]:
        vmax = self.profile_velocity * TICKS_PER_S_PER_VELOCITY_UNIT or self.NO_LOAD_TICKS_PER_S
        amax = self.profile_acceleration * TICKS_PER_S2_PER_ACCELERATION_UNIT or self.MOTOR_TICKS_PER_S2
        return min(vmax, self.NO_LOAD_TICKS_PER_S), amax

    def advance(self) -> None:
        now = self._clock()
        dt, self._t = max(0.0, now - self._t), now
        if not self.torque:
            self.velocity = 0.0
            return
        vmax, amax = self._limits()
        steps = min(int(math.ceil(dt / self.STEP_S)), 200_000)
        h = dt / steps if steps else 0.0
        for _ in range(steps):
            if self.mode == dxl.VELOCITY_MODE:
                wanted = max(-vmax, min(vmax, self.goal_velocity * TICKS_PER_S_PER_VELOCITY_UNIT))
            else:
                error = self.goal_position - self.position
                wanted = math.copysign(min(vmax, math.sqrt(2.0 * amax * abs(error))), error)
            change = max(-amax * h, min(amax * h, wanted - self.velocity))
            self.velocity += change
            self.position += self.velocity * h
            if (
                self.mode != dxl.VELOCITY_MODE
                and abs(self.goal_position - self.position) < 0.5
                and abs(self.velocity) < amax * h * 2
            ):
                self.position, self.velocity = float(self.goal_position), 0.0


class DynamixelEmulator:
    """Turns received bytes into status packets for one XM540-W150 (``servo_id``, default 1)."""

    protocol = "dynamixel"

    def __init__(
        self,
        device: ServoModel | None = None,
        servo_id: int = 1,
        firmware: int = 46,
        model_number: int = dxl.MODEL_XM540_W150,
        settings=None,
        clock: Callable[[], float] | None = None,
        lock: threading.Lock | None = None,
    ):
        self.clock = clock or time.monotonic
        self.device = device or ServoModel(self.clock)
        self.servo_id = servo_id
        self.firmware = firmware
        self.settings = settings or dxl.SETTINGS  # the pty server answers only at this speed
        self.lock = lock or threading.Lock()
        self.memory = bytearray(dxl.CONTROL_TABLE_END)
        defaults = {
            "model_number": model_number,
            "firmware_version": firmware,
            "id": servo_id,
            "baud_rate": 1,
            "drive_mode": 0,
            "operating_mode": dxl.POSITION_MODE,
            "velocity_limit": 230,
            "max_position_limit": 4095,
            "min_position_limit": 0,
        }
        for name, value in defaults.items():
            self._store(name, value)
        self._store("goal_position", self.device.goal_position)
        self.hardware_error = 0
        self.crc_errors = 0
        self._buffer = bytearray()

    # --- faults a real servo has -------------------------------------------------------------
    def trip(self, bits: int = 1 << 5) -> None:
        """A hardware error (default: overload): the torque goes off, every status carries the alert."""
        with self.lock:
            self.hardware_error |= bits
            self.device.advance()
            self.device.torque = False

    # --- memory --------------------------------------------------------------------------------
    def _store(self, name: str, value: int) -> None:
        register = dxl.CONTROL_TABLE[name]
        self.memory[register.address : register.address + register.size] = register.encode(value)

    def value(self, name: str) -> int:
        register = dxl.CONTROL_TABLE[name]
        return register.decode(bytes(self.memory[register.address :]))

    def _refresh(self) -> None:
        d = self.device
        d.advance()
        self._store("torque_enable", int(d.torque))
        self._store("hardware_error_status", self.hardware_error)
        self._store("present_position", int(round(d.position)))
        self._store("present_velocity", int(round(d.velocity / TICKS_PER_S_PER_VELOCITY_UNIT)))
        moving = abs(d.velocity) > 0.5 * TICKS_PER_S_PER_VELOCITY_UNIT
        self._store("moving", int(moving))

    # --- framing -------------------------------------------------------------------------------
    def receive(self, data: bytes, arrives=None) -> list[tuple[str, bytes | None]]:
        """Every complete packet -> (command name, status packet or None); ``arrives(name)``
        False means it was lost on the way."""
        self._buffer += data
        out: list[tuple[str, bytes | None]] = []
        while True:
            raw, _ = dxl.split_packet(self._buffer)
            if raw is None:
                if len(self._buffer) > 1024:  # a length field garbled into a huge one
                    self._buffer.clear()
                return out
            servo_id = raw[4]
            try:
                packet = dxl.parse_packet(raw)
            except ValueError:
                self.crc_errors += 1
                name = "CRC"
                reply = (
                    dxl.status_packet(self.servo_id, self._error(dxl.CRC_ERROR)) if servo_id == self.servo_id else None
                )
                out.append((name, reply if arrives is None or arrives(name) else None))
                continue
            if packet.instruction == dxl.STATUS or packet.servo_id not in (self.servo_id, dxl.BROADCAST_ID):
                continue  # another device's traffic on the bus
            name = self._name(packet)
            if arrives is not None and not arrives(name):
                out.append((name, None))
                continue
            with self.lock:
                reply = self.handle(packet)
            out.append((name, reply))

    @staticmethod
    def _name(packet: dxl.Packet) -> str:
        base = dxl.INSTRUCTIONS.get(packet.instruction, f"INST_{packet.instruction:02X}")
        if packet.instruction in (dxl.READ, dxl.WRITE) and len(packet.params) >= 2:
            return f"{base}_{int.from_bytes(packet.params[:2], 'little')}"
        return base

    def _error(self, code: int = 0) -> int:
        return code | (dxl.ALERT if self.hardware_error else 0)

    # --- the firmware --------------------------------------------------------------------------
    def handle(self, packet: dxl.Packet) -> bytes | None:
        """One instruction -> its status packet (a broadcast gets one only for PING)."""
        self._refresh()
        error, params = self._dispatch(packet)
        if packet.servo_id == dxl.BROADCAST_ID and packet.instruction != dxl.PING:
            return None
        return dxl.status_packet(self.servo_id, self._error(error), params)

    def _dispatch(self, packet: dxl.Packet) -> tuple[int, bytes]:
        p = packet.params
        if packet.instruction == dxl.PING:
            return 0, bytes(self.memory[0:2]) + bytes([self.firmware])
        if packet.instruction == dxl.REBOOT:
            self.hardware_error = 0
            self.device.torque = False
            self.device.velocity = 0.0
            self._refresh()
            return 0, b""
        if packet.instruction == dxl.READ:
            if len(p) != 4:
                return dxl.DATA_LENGTH_ERROR, b""
            address, length = int.from_bytes(p[:2], "little"), int.from_bytes(p[2:4], "little")
            if address + length > len(self.memory) or length == 0:
                return dxl.DATA_RANGE_ERROR, b""
            return 0, bytes(self.memory[address : address + length])
        if packet.instruction == dxl.WRITE:
            if len(p) < 3:
                return dxl.DATA_LENGTH_ERROR, b""
            return self._write(int.from_bytes(p[:2], "little"), p[2:]), b""
        return dxl.INSTRUCTION_ERROR, b""

    def _write(self, address: int, data: bytes) -> int:
        register = dxl.register_at(address)
        if register is None or address + len(data) > len(self.memory):
            return dxl.DATA_RANGE_ERROR
        if len(data) != register.size:
            return dxl.DATA_LENGTH_ERROR
        if not register.writable or (register.eeprom and self.device.torque):
            return dxl.ACCESS_ERROR
        value = register.decode(data)
        d = self.device
        if register.name == "goal_position":
            if not self.value("min_position_limit") <= value <= self.value("max_position_limit"):
                return dxl.DATA_LIMIT_ERROR
            d.goal_position = value
        elif register.name == "goal_velocity":
            if abs(value) > self.value("velocity_limit"):
                return dxl.DATA_LIMIT_ERROR
            d.goal_velocity = value
        elif register.name == "torque_enable":
            if value not in (0, 1):
                return dxl.DATA_RANGE_ERROR
            if value and self.hardware_error:
                return dxl.RESULT_FAIL  # torque stays off until REBOOT
            d.advance()  # the motion so far was with the torque as it was
            d.torque = bool(value)
        elif register.name == "operating_mode":
            if value not in (0, 1, 3, 4, 5, 16):
                return dxl.DATA_RANGE_ERROR
            d.mode = value
        elif register.name in ("profile_velocity", "profile_acceleration"):
            setattr(d, register.name, value)
        elif register.name in ("id", "baud_rate"):
            return dxl.ACCESS_ERROR if register.name == "id" else 0  # chembt never renumbers the servo
        self.memory[address : address + register.size] = data
        return 0

    def poll(self) -> None:
        """The servo moves on its own: integrate so a long silence does not become one big step."""
        with self.lock:
            self.device.advance()
