"""panda8's wrist servo, a Dynamixel XM540-W150, over Dynamixel Protocol 2.0 and pyserial.

Three layers, one file, so that the driver and the emulator share one definition of every byte:

* the wire format: instruction and status packets (header ``FF FF FD 00``, ID, length,
  instruction, parameters with byte stuffing, CRC-16 over polynomial 0x8005), and the
  XM540's control table entries chembt uses (:data:`CONTROL_TABLE`);
* :class:`Dynamixel`: one servo on one port: PING, READ, WRITE, REBOOT; every reply awaited
  for a timeout and asked for once more (:class:`chembt.devices.serial_link.SerialLink`),
  then a DeviceError naming the port and the instruction; a status packet's error byte
  becomes a DeviceError naming the error; every packet goes to ``on_event`` as hex;
* :class:`WristServo`: the servo as panda8's 8th joint (``servo_joint``) in radians, with the
  URDF's zero and direction and the joint limits of :data:`chembt.robots.urdf.SERVO`.

Units (XM540 e-manual): position 4096 ticks a turn (0.088 deg), velocity 0.229 rpm,
profile acceleration 214.577 rev/min^2. The factory link is 57600 baud 8N1.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from chembt.capabilities import Emitter
from chembt.devices.serial_link import SerialDriver, SerialLink
from chembt.devices.settings import SerialSettings
from chembt.errors import DeviceError
from chembt.robots.urdf import SERVO

# --- wire format -----------------------------------------------------------------------

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252

PING, READ, WRITE, REBOOT, STATUS = 0x01, 0x02, 0x03, 0x08, 0x55
INSTRUCTIONS = {PING: "PING", READ: "READ", WRITE: "WRITE", REBOOT: "REBOOT", STATUS: "STATUS"}

# status packet error byte: bit 7 is the hardware alert, bits 0-6 the instruction's result
ALERT = 0x80
ERRORS = {
    1: "Result Fail",
    2: "Instruction Error",
    3: "CRC Error",
    4: "Data Range Error",
    5: "Data Length Error",
    6: "Data Limit Error",
    7: "Access Error",
}
RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE_ERROR, DATA_LENGTH_ERROR, DATA_LIMIT_ERROR, ACCESS_ERROR = range(
    1, 8
)
# Hardware Error Status (70) bits
HARDWARE_ERRORS = {0: "input voltage", 2: "overheating", 3: "motor encoder", 4: "electrical shock", 5: "overload"}

MODEL_XM540_W150 = 1120
TICKS_PER_TURN = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_TURN
RPM_PER_VELOCITY_UNIT = 0.229
RAD_S_PER_VELOCITY_UNIT = RPM_PER_VELOCITY_UNIT * 2.0 * math.pi / 60.0
REV_MIN2_PER_ACCELERATION_UNIT = 214.577
RAD_S2_PER_ACCELERATION_UNIT = REV_MIN2_PER_ACCELERATION_UNIT * 2.0 * math.pi / 3600.0

VELOCITY_MODE, POSITION_MODE = 1, 3
SETTINGS = SerialSettings(baudrate=57600, bytesize=8, parity="N", stopbits=1, timeout_s=0.1)
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}


def _crc_table() -> list[int]:
    """The Dynamixel CRC-16 table: polynomial 0x8005, MSB first, initial value 0."""
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """CRC-16 of ``data`` as Protocol 2.0 computes it (over header to last parameter)."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing: an ``FF FF FD`` inside a packet's body gets an extra ``FD``, so it is
    never read as a header."""
    out, i = bytearray(), 0
    while i < len(body):
        out.append(body[i])
        if body[i] == 0xFD and out[-3:] == b"\xff\xff\xfd" and len(out) >= 3:
            out.append(0xFD)
        i += 1
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Undo :func:`stuff`."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if out[-3:] == b"\xff\xff\xfd" and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed byte
        i += 1
    return bytes(out)


def _packet(servo_id: int, body: bytes) -> bytes:
    stuffed = stuff(body)
    head = HEADER + bytes([servo_id]) + (len(stuffed) + 2).to_bytes(2, "little")
    frame = head + stuffed
    return frame + crc16(frame).to_bytes(2, "little")


def instruction_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """``FF FF FD 00 ID LEN_L LEN_H INST PARAM... CRC_L CRC_H``."""
    return _packet(servo_id, bytes([instruction]) + bytes(params))


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """``FF FF FD 00 ID LEN_L LEN_H 55 ERR PARAM... CRC_L CRC_H``."""
    return _packet(servo_id, bytes([STATUS, error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """A decoded packet; ``error`` is None for instruction packets."""

    servo_id: int
    instruction: int
    params: bytes
    error: int | None = None


def split_packet(buffer: bytearray) -> tuple[bytes | None, bool]:
    """Take the first complete packet off ``buffer`` -> (its bytes or None, whether more may
    come). Bytes before a header are noise and dropped."""
    start = buffer.find(HEADER)
    if start < 0:
        keep = next((n for n in (3, 2, 1) if buffer.endswith(HEADER[:n])), 0)  # a header may be arriving
        del buffer[: len(buffer) - keep]
        return None, True
    del buffer[:start]
    if len(buffer) < 7:
        return None, True
    total = 7 + int.from_bytes(buffer[5:7], "little")
    if len(buffer) < total:
        return None, True
    raw = bytes(buffer[:total])
    del buffer[:total]
    return raw, False


def parse_packet(raw: bytes) -> Packet:
    """Decode one whole packet; ValueError for a bad header, length or CRC."""
    if len(raw) < 10 or not raw.startswith(HEADER):
        raise ValueError("not a Protocol 2.0 packet")
    length = int.from_bytes(raw[5:7], "little")
    if len(raw) != 7 + length:
        raise ValueError(f"length field {length} but {len(raw) - 7} bytes follow it")
    expected = crc16(raw[:-2])
    got = int.from_bytes(raw[-2:], "little")
    if got != expected:
        raise ValueError(f"CRC {got:04X}, expected {expected:04X}")
    body = unstuff(raw[7:-2])
    if body[0] == STATUS:
        if len(body) < 2:
            raise ValueError("status packet without an error byte")
        return Packet(raw[4], STATUS, body[2:], body[1])
    return Packet(raw[4], body[0], body[1:])


def describe_error(error: int) -> str:
    parts = []
    if error & 0x7F:
        parts.append(ERRORS.get(error & 0x7F, f"error {error & 0x7F}"))
    if error & ALERT:
        parts.append("hardware alert")
    return ", ".join(parts) or "no error"


def describe_hardware_error(bits: int) -> str:
    names = [name for bit, name in HARDWARE_ERRORS.items() if bits & (1 << bit)]
    return ", ".join(names) or ("none" if not bits else f"bits 0x{bits:02X}")


# --- control table ---------------------------------------------------------------------


@dataclass(frozen=True)
class Register:
    """One control table entry: where it is, how wide, whether signed, who may write it."""

    name: str
    address: int
    size: int
    signed: bool = False
    writable: bool = True
    eeprom: bool = False  # EEPROM entries take writes only while the torque is off

    def encode(self, value: int) -> bytes:
        return int(value).to_bytes(self.size, "little", signed=self.signed)

    def decode(self, data: bytes) -> int:
        return int.from_bytes(data[: self.size], "little", signed=self.signed)


CONTROL_TABLE = {
    r.name: r
    for r in (
        Register("model_number", 0, 2, writable=False, eeprom=True),
        Register("firmware_version", 6, 1, writable=False, eeprom=True),
        Register("id", 7, 1, eeprom=True),
        Register("baud_rate", 8, 1, eeprom=True),
        Register("drive_mode", 10, 1, eeprom=True),
        Register("operating_mode", 11, 1, eeprom=True),
        Register("velocity_limit", 44, 4, eeprom=True),
        Register("max_position_limit", 48, 4, eeprom=True),
        Register("min_position_limit", 52, 4, eeprom=True),
        Register("torque_enable", 64, 1),
        Register("hardware_error_status", 70, 1, writable=False),
        Register("goal_velocity", 104, 4, signed=True),
        Register("profile_acceleration", 108, 4),
        Register("profile_velocity", 112, 4),
        Register("goal_position", 116, 4, signed=True),
        Register("moving", 122, 1, writable=False),
        Register("present_velocity", 128, 4, signed=True, writable=False),
        Register("present_position", 132, 4, signed=True, writable=False),
    )
}
CONTROL_TABLE_END = 136  # one past the last byte chembt uses


def register_at(address: int) -> Register | None:
    return next((r for r in CONTROL_TABLE.values() if r.address == address), None)


# --- one servo on a port ---------------------------------------------------------------


class PacketLink(SerialLink):
    """A SerialLink for binary packets: replies framed by their length field, traffic as hex."""

    def render(self, raw: bytes) -> str:
        return raw.hex(" ")

    def frame(self, buffer: bytearray, terminator: bytes) -> bytes | None:
        return split_packet(bytearray(buffer))[0]  # on a copy: the trail keeps every byte heard


class Dynamixel(SerialDriver, Emitter):
    """One Protocol 2.0 servo with ID ``servo_id`` on ``port``.

    Reads and writes go through :meth:`read` and :meth:`write` by control table name. A
    status packet's error (Access Error when an EEPROM entry is written with the torque on,
    Data Limit Error for a goal beyond the limits, ...) is a DeviceError; its hardware alert
    bit makes the driver read Hardware Error Status and name it.
    """

    def __init__(
        self,
        port: str,
        servo_id: int = 1,
        settings: SerialSettings | None = None,
        device_id: str = "servo",
        clock=None,
        on_event=None,
        serial_factory=None,
    ):
        if not 0 <= int(servo_id) <= MAX_ID:
            raise DeviceError(f"servo id {servo_id} is not between 0 and {MAX_ID}")
        self.device_id = device_id
        self.servo_id = int(servo_id)
        self.label = f"Dynamixel servo id {self.servo_id}"
        self.settings = settings or SETTINGS
        # SerialDriver._open with a PacketLink: the same port handling, binary framing
        self.port, self.on_event, self._clock, self._t0 = port, on_event, clock, time.monotonic()
        options = {} if serial_factory is None else {"serial_factory": serial_factory}
        self.link = PacketLink(port, self.settings, self.label, self._emit, **options)
        self.hardware_error = 0

    def _parse(self, raw: bytes) -> Packet:
        packet = parse_packet(raw)
        if packet.instruction != STATUS:
            raise ValueError("an instruction packet where a status was expected (an echo?)")
        if packet.servo_id != self.servo_id:
            raise ValueError(f"status from id {packet.servo_id}, expected {self.servo_id}")
        return packet

    def _exchange(self, instruction: int, params: bytes, command: str, alert_ok: bool = False) -> Packet:
        packet = self.link.transact(instruction_packet(self.servo_id, instruction, params), command, self._parse)
        if packet.error & 0x7F:
            self._emit(
                "device_fault",
                port=self.port,
                command=command,
                fault="status_error",
                error=describe_error(packet.error),
            )
            raise DeviceError(f"{self.label} on {self.port}: {command} answered {describe_error(packet.error)}")
        if packet.error & ALERT and not alert_ok:
            self.hardware_error = self.read_block("hardware_error_status", "hardware_error_status", alert_ok=True)[
                "hardware_error_status"
            ]
            self._emit(
                "device_fault",
                port=self.port,
                command=command,
                fault="hardware_error",
                hardware_error=describe_hardware_error(self.hardware_error),
            )
            raise DeviceError(
                f"{self.label} on {self.port}: hardware error "
                f"({describe_hardware_error(self.hardware_error)}) after {command}; the servo "
                "has switched its torque off: power it off and on (or REBOOT) before going on"
            )
        return packet

    def ping(self) -> tuple[int, int]:
        """(model number, firmware version) from the PING status."""
        packet = self._exchange(PING, b"", "PING")
        if len(packet.params) != 3:
            raise DeviceError(
                f"{self.label} on {self.port}: PING status has {len(packet.params)} parameters, expected 3"
            )
        return int.from_bytes(packet.params[:2], "little"), packet.params[2]

    def read_block(self, first: str, last: str, alert_ok: bool = False) -> dict[str, int]:
        """Every entry from ``first`` to ``last`` (consecutive) in one READ."""
        a, b = CONTROL_TABLE[first], CONTROL_TABLE[last]
        length = b.address + b.size - a.address
        command = f"READ {first} ({a.address})" if a is b else f"READ {first}..{last} ({a.address}+{length})"
        packet = self._exchange(READ, a.address.to_bytes(2, "little") + length.to_bytes(2, "little"), command, alert_ok)
        if len(packet.params) != length:
            raise DeviceError(
                f"{self.label} on {self.port}: {command} returned {len(packet.params)} bytes, expected {length}"
            )
        return {
            r.name: r.decode(packet.params[r.address - a.address :])
            for r in CONTROL_TABLE.values()
            if a.address <= r.address and r.address + r.size <= a.address + length
        }

    def read(self, name: str) -> int:
        return self.read_block(name, name)[name]

    def write(self, name: str, value: int) -> None:
        register = CONTROL_TABLE[name]
        command = f"WRITE {name} ({register.address}) = {int(value)}"
        self._exchange(WRITE, register.address.to_bytes(2, "little") + register.encode(value), command)

    def reboot(self) -> None:
        """REBOOT clears a hardware error (the torque comes back off)."""
        self._exchange(REBOOT, b"", "REBOOT")
        self.hardware_error = 0


# --- the 8th joint ---------------------------------------------------------------------

STREAM_DT_S = 0.02  # goal positions streamed at 50 Hz while following a trajectory
STREAM_ACCELERATION_FACTOR = 10.0  # profile acceleration while streaming, times the joint's limit
SETTLED_RAD = 0.005  # the end of a trajectory is reached within this (about 3 ticks)
SETTLE_TIMEOUT_S = 1.0
GUARD_PERIOD_S = 0.05  # the longest expected gap between two guard() calls (backend steps)


class WristServo(Emitter):
    """The XM540-W150 as panda8's ``servo_joint``: radians and rad/s in, ticks and 0.229 rpm out.

    Zero and direction: joint angle 0 is the middle of the servo's single turn (tick 2048),
    the URDF's zero, where the fingers close horizontally. The servo counts up turning
    counter-clockwise seen from the horn, which is the positive sense about the URDF's joint
    axis (+z out of the horn face, chembt.robots.urdf.ServoMount), so the direction is +1.
    A bench whose horn was bolted on at another spline tooth passes ``zero_tick``.

    Limits: the joint's (chembt.robots.urdf.SERVO: +-2 rad, 2 rad/s, 6 rad/s^2) are also
    written to the servo (Min/Max Position Limit, Profile Velocity and Acceleration), so the
    servo itself refuses a goal beyond them and never moves faster than the planner assumed.
    In velocity mode the servo ignores its position limits, so :meth:`guard` (called every
    backend step) stops it at a limit.

    While a trajectory is followed a thread streams its samples as goal positions every
    ``stream_dt_s`` and reads the present state back in the same cycle; events from that
    thread are queued and handed over by :meth:`drain_events` on the run's thread.
    """

    joint_name = "servo_joint"

    def __init__(
        self,
        port: str,
        servo_id: int = 1,
        settings: SerialSettings | None = None,
        clock=None,
        on_event=None,
        zero_tick: int = TICKS_PER_TURN // 2,
        direction: int = 1,
        stream_dt_s: float = STREAM_DT_S,
        serial_factory=None,
    ):
        if direction not in (1, -1):
            raise DeviceError(f"servo direction {direction!r} is not +1 or -1")
        self.device_id = "servo"
        self.on_event = on_event
        self.zero_tick, self.direction = int(zero_tick), direction
        limits = SERVO
        self.lower, self.upper = limits.lower, limits.upper
        self.velocity_limit, self.acceleration_limit = limits.velocity, limits.acceleration
        self.stream_dt_s = stream_dt_s
        self._clock = clock
        self._t0 = time.monotonic()
        self.servo = Dynamixel(
            port,
            servo_id,
            settings,
            device_id="servo",
            clock=clock,
            on_event=self._deliver,
            serial_factory=serial_factory,
        )
        self.servo._t0 = self._t0  # without a clock, both stamp from the same origin
        self.port = port
        self.mode: int | None = None  # the operating mode chembt set (None: not yet configured)
        self._events: queue.Queue = queue.Queue()
        self._state: tuple[float, float, float] | None = None  # (q, v, stamp) read by the stream
        self._stream: threading.Thread | None = None
        self._stop_stream = threading.Event()
        self.stream_error: DeviceError | None = None
        self.goals_sent = 0
        self._velocity = 0.0
        self._profile_acceleration: int | None = None
        self._goal_units: int | None = None  # the goal velocity last written (velocity mode)

    # -- units ------------------------------------------------------------------------------
    def ticks(self, q: float) -> int:
        return self.zero_tick + self.direction * int(round(q / RAD_PER_TICK))

    def radians(self, ticks: int) -> float:
        return self.direction * (ticks - self.zero_tick) * RAD_PER_TICK

    def velocity_units(self, v: float) -> int:
        return self.direction * int(round(v / RAD_S_PER_VELOCITY_UNIT))

    def rad_s(self, units: int) -> float:
        return self.direction * units * RAD_S_PER_VELOCITY_UNIT

    # -- events -------------------------------------------------------------------------------
    def _now(self) -> float:
        return self._clock.now() if self._clock is not None else time.monotonic() - self._t0

    def _emit_event(self, event: dict) -> None:
        if self.on_event is not None:
            self.on_event(event)

    def _emit(self, kind: str, **fields) -> None:
        self._deliver({"kind": kind, "device": self.device_id, "stamp": self._now(), **fields})

    def _deliver(self, event: dict) -> None:
        """Events of the stream thread wait in a queue for the run's thread."""
        if self._stream is not None and threading.current_thread() is self._stream:
            self._events.put(event)
        else:
            self.drain_events()
            self._emit_event(event)

    def drain_events(self) -> None:
        while True:
            try:
                self._emit_event(self._events.get_nowait())
            except queue.Empty:
                return

    # -- checks ---------------------------------------------------------------------------
    def identify(self) -> str:
        """PING and Model Number: an XM540-W150 (1120), or a DeviceError saying what answered."""
        model, firmware = self.servo.ping()
        number = self.servo.read("model_number")
        if model != MODEL_XM540_W150 or number != MODEL_XM540_W150:
            raise DeviceError(
                f"{self.servo.label} on {self.port}: model number {number} (PING said {model}), "
                f"expected {MODEL_XM540_W150} for an XM540-W150"
            )
        return f"XM540-W150 (model {number}) firmware {firmware} id {self.servo.servo_id}"

    def check(self) -> str:
        """Preflight: identity, no hardware error, the joint within its limits. Reads only."""
        identity = self.identify()
        hardware = self.servo.read("hardware_error_status")
        if hardware:
            raise DeviceError(
                f"{self.servo.label} on {self.port}: hardware error "
                f"({describe_hardware_error(hardware)}); power-cycle or REBOOT it first"
            )
        q, _, _ = self.joint_state()
        if not self.lower - 1e-3 <= q <= self.upper + 1e-3:
            raise DeviceError(
                f"{self.servo.label} on {self.port}: servo_joint at {q:.3f} rad is outside "
                f"{self.lower:g}..{self.upper:g} rad"
            )
        torque = self.servo.read("torque_enable")
        return f"{identity} on {self.port}: {q:.3f} rad, torque {'on' if torque else 'off'}"

    # -- state ------------------------------------------------------------------------------
    def _read_state(self) -> tuple[float, float, float]:
        values = self.servo.read_block("present_velocity", "present_position")
        state = (self.radians(values["present_position"]), self.rad_s(values["present_velocity"]), self._now())
        self._state = state
        return state

    def joint_state(self) -> tuple[float, float, float]:
        """(position rad, velocity rad/s, stamp); while streaming, the stream's latest read."""
        if self.is_following() and self._state is not None:
            return self._state
        return self._read_state()

    # -- configuration ----------------------------------------------------------------------
    def _configure(self, mode: int) -> None:
        """Drive and operating mode, limits and profiles, then the torque on, holding where it is.

        Drive Mode, Operating Mode and the position limits are EEPROM entries the servo takes
        only with its torque off. So a change of mode switches the torque off, but only
        while the servo stands still and only for the few writes (milliseconds): nothing
        drives the horn meanwhile, and the gear train's friction (152:1) is what holds the
        hand. A follow afterwards checks that the joint is where the trajectory starts.
        Nothing is written that already has the wanted value (EEPROM wears).
        """
        if self.mode == mode:
            return
        s = self.servo
        present = s.read_block("drive_mode", "min_position_limit")  # one READ of addresses 10..55
        # Drive Mode 0: the normal direction (counter-clockwise positive) and velocity-based
        # profiles, which is what the units here and the profile registers assume
        low, high = sorted((self.ticks(self.lower), self.ticks(self.upper)))
        wanted = {"drive_mode": 0, "operating_mode": mode, "min_position_limit": low, "max_position_limit": high}
        eeprom = {name: value for name, value in wanted.items() if present[name] != value}
        current = present["operating_mode"]
        if eeprom:
            self._wait_still(current, mode)
            s.write("torque_enable", 0)
            for name, value in eeprom.items():
                s.write(name, value)
        s.write("profile_velocity", max(1, int(self.velocity_limit / RAD_S_PER_VELOCITY_UNIT)))
        self._profile_acceleration = None
        self._set_profile_acceleration(self.acceleration_limit)
        if mode == POSITION_MODE:
            s.write("goal_position", s.read("present_position"))  # hold: no jump when the torque comes on
        else:
            s.write("goal_velocity", 0)
            self._velocity, self._goal_units = 0.0, 0
        s.write("torque_enable", 1)
        self.mode = mode
        self._emit("servo_mode", mode="position" if mode == POSITION_MODE else "velocity")

    def _wait_still(self, current: int, mode: int, timeout_s: float = 1.0) -> None:
        """A mode change needs the torque off: only with the servo standing still (a
        velocity command of zero brakes at the profile acceleration: at most 0.35 s)."""
        deadline = time.monotonic() + timeout_s
        while True:
            _, v, _ = self._read_state()
            if abs(v) <= 0.05:
                return
            if time.monotonic() >= deadline:
                raise DeviceError(
                    f"{self.servo.label} on {self.port}: will not change operating mode "
                    f"{current} -> {mode} while turning at {v:.2f} rad/s"
                )
            time.sleep(0.01)  # wall time: this is the real servo (or its emulator) coming to rest

    def _check_position(self, q: float) -> None:
        if not self.lower - 1e-6 <= q <= self.upper + 1e-6:
            raise DeviceError(
                f"{self.servo.label} on {self.port}: servo_joint goal {q:.3f} rad is outside "
                f"{self.lower:g}..{self.upper:g} rad"
            )

    def move_to(self, q: float) -> None:
        """One goal position (position mode, the profile limits apply)."""
        self._check_position(q)
        self._configure(POSITION_MODE)
        self.servo.write("goal_position", self.ticks(q))

    # -- following --------------------------------------------------------------------------
    def follow(self, times: np.ndarray, positions: np.ndarray, start: float | None = None) -> None:
        """Stream ``positions`` (rad) at ``times`` (s from ``start``, the run clock) as goal
        positions every ``stream_dt_s``, on a thread; returns at once."""
        positions = np.asarray(positions, float)
        self.prepare_follow(positions)
        self.stream_error = None
        self._stop_stream.clear()
        start = self._now() if start is None else start
        self._stream = threading.Thread(
            target=self._run_stream,
            args=(np.asarray(times, float), positions, start),
            name=f"servo stream {self.port}",
            daemon=True,
        )
        self._stream.start()

    def _set_profile_acceleration(self, rad_s2: float) -> None:
        units = max(1, int(rad_s2 / RAD_S2_PER_ACCELERATION_UNIT))
        if units != self._profile_acceleration:
            self.servo.write("profile_acceleration", units)
            self._profile_acceleration = units

    def prepare_follow(self, positions) -> None:
        """Check a trajectory's servo positions against the limits and put the servo in
        position mode (which may wait for it to stand still), before anything else moves."""
        positions = np.asarray(positions, float)
        if positions.size and not (positions.min() >= self.lower - 1e-6 and positions.max() <= self.upper + 1e-6):
            raise DeviceError(
                f"{self.servo.label} on {self.port}: the trajectory takes servo_joint to "
                f"{positions.min():.3f}..{positions.max():.3f} rad, outside "
                f"{self.lower:g}..{self.upper:g} rad"
            )
        self.stop_stream()
        self._configure(POSITION_MODE)

    def _run_stream(self, times: np.ndarray, positions: np.ndarray, start: float) -> None:
        """Each goal is the sample one period ahead, so the servo's profile (which brakes
        toward every goal) is where the trajectory is when the next goal comes; the profile
        acceleration is raised for the stream (the trajectory is already within the joint's
        acceleration) so the profile does not lag. After the last sample the stream holds
        the end goal until the servo has settled there."""
        duration = float(times[-1]) if len(times) else 0.0
        end = float(positions[-1])
        try:
            self._set_profile_acceleration(STREAM_ACCELERATION_FACTOR * self.acceleration_limit)
            settle_until = None
            while not self._stop_stream.is_set():
                t = self._now() - start
                q = float(np.interp(t + self.stream_dt_s, times, positions))
                self.servo.write("goal_position", self.ticks(q))
                self.goals_sent += 1
                position, velocity, _ = self._read_state()
                if t >= duration:
                    if abs(position - end) <= SETTLED_RAD and abs(velocity) <= 0.05:
                        break
                    settle_until = settle_until or t + SETTLE_TIMEOUT_S
                    if t > settle_until:
                        raise DeviceError(
                            f"{self.servo.label} on {self.port}: servo_joint did not reach "
                            f"{end:.3f} rad within {SETTLE_TIMEOUT_S:g} s of the trajectory's end "
                            f"(at {position:.3f} rad)"
                        )
                self._stop_stream.wait(max(0.0, self.stream_dt_s - (self._now() - start - t)))
            self._set_profile_acceleration(self.acceleration_limit)
        except DeviceError as exc:
            self.stream_error = exc

    def is_following(self) -> bool:
        return self._stream is not None and self._stream.is_alive()

    def stop_stream(self) -> None:
        if self._stream is not None:
            self._stop_stream.set()
            if threading.current_thread() is not self._stream:
                self._stream.join(timeout=2.0)
            self.drain_events()

    # -- velocity ---------------------------------------------------------------------------
    def set_velocity(self, v: float) -> None:
        """Goal velocity (rad/s) in velocity mode; held until changed. Not beyond the joint's
        velocity limit, and never further out past a position limit."""
        if abs(v) > self.velocity_limit + 1e-9:
            raise DeviceError(
                f"{self.servo.label} on {self.port}: servo_joint velocity {v:.3f} rad/s is beyond "
                f"its {self.velocity_limit:g} rad/s limit"
            )
        self.stop_stream()
        self._configure(VELOCITY_MODE)
        if self._too_near_a_limit(self._recent_state()[0], v):
            v = 0.0  # at a limit: only back inside
        units = self.velocity_units(v)
        if units != self._goal_units:  # a pouring controller repeats itself every tick
            self.servo.write("goal_velocity", units)
            self._goal_units = units
        self._velocity = v

    def _recent_state(self, max_age_s: float = 0.05) -> tuple[float, float, float]:
        """The last state read if it is younger than ``max_age_s``, else a new read."""
        if self._state is not None and self._now() - self._state[2] <= max_age_s:
            return self._state
        return self._read_state()

    def _too_near_a_limit(self, q: float, v: float) -> bool:
        """Moving toward a limit closer than the braking distance (at the profile
        acceleration) plus one guard period's travel."""
        margin = v * v / (2 * self.acceleration_limit) + abs(v) * GUARD_PERIOD_S
        return (v > 0 and q >= self.upper - margin) or (v < 0 and q <= self.lower + margin)

    def guard(self) -> None:
        """Velocity mode ignores the position limits: stop at one (called every backend step)."""
        self.drain_events()
        if self.mode != VELOCITY_MODE or not self._velocity:
            return
        q = self._recent_state(max_age_s=0.02)[0]
        if self._too_near_a_limit(q, self._velocity):
            self.servo.write("goal_velocity", 0)
            self._velocity, self._goal_units = 0.0, 0
            self._emit("servo_limit", position=q)

    # -- stopping ---------------------------------------------------------------------------
    def stop(self) -> None:
        """Stand still with the torque ON.

        Switching the torque off would stop the servo too, but then nothing holds the hand
        about the servo axis: a grasped vessel's weight turns it (a side-grasped beaker
        tips and spills, or slips out of the fingers) and the hand can swing into the arm. So
        a stop holds the present position (position mode) or commands zero velocity
        (velocity mode); the operator switches the servo's power off once the hand is empty.
        """
        self.stop_stream()
        if self.mode == VELOCITY_MODE:
            self.servo.write("goal_velocity", 0)
            self._velocity, self._goal_units = 0.0, 0
        elif self.mode == POSITION_MODE:
            self.servo.write("goal_position", self.servo.read("present_position"))
        self._emit("servo_stop")

    def close(self) -> None:
        """Ends the stream and closes the port; the torque stays as it is (see :meth:`stop`)."""
        self.stop_stream()
        self.servo.close()


def probe_servo(port: str, servo_id: int = 1, settings: SerialSettings | None = None) -> dict:
    """``chembt devices probe --driver dynamixel``: identity and readings as plain JSON data."""
    servo = WristServo(port, servo_id, settings)
    try:
        identity = servo.identify()
        values = servo.servo.read_block("torque_enable", "present_position")
        mode = servo.servo.read("operating_mode")
        q, v, _ = servo.joint_state()
        return {
            "driver": "dynamixel",
            "port": port,
            "identity": identity,
            "readings": {
                "position": {"value": round(q, 6), "unit": "rad", "ticks": values["present_position"]},
                "velocity": {"value": round(v, 6), "unit": "rad/s", "raw": values["present_velocity"]},
                "operating_mode": {VELOCITY_MODE: "velocity", POSITION_MODE: "position"}.get(mode, mode),
                "torque_enabled": bool(values["torque_enable"]),
                "hardware_error": describe_hardware_error(values["hardware_error_status"]),
            },
        }
    finally:
        servo.close()


__all__ = [
    "CONTROL_TABLE",
    "Dynamixel",
    "MODEL_XM540_W150",
    "Packet",
    "Register",
    "SETTINGS",
    "WristServo",
    "crc16",
    "instruction_packet",
    "parse_packet",
    "probe_servo",
    "split_packet",
    "status_packet",
    "stuff",
    "unstuff",
]
