"""``chembt emulate`` and ``chembt devices probe`` as a user runs them: separate processes, a real pty."""

import json
import signal
import subprocess
import sys
import time

import pytest


def chembt(*args, timeout=20):
    return subprocess.run([sys.executable, "-m", "chembt", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def emulator():
    procs = []

    def start(*args):
        proc = subprocess.Popen(
            [sys.executable, "-m", "chembt", "emulate", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(proc)
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), proc.stderr.read()
        return proc, path

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_emulate_prints_the_port_serves_and_stops_cleanly(emulator, sig):
    proc, path = emulator("ika")
    probe = chembt("devices", "probe", "--driver", "ika", "--port", path)
    assert probe.returncode == 0, probe.stderr
    data = json.loads(probe.stdout)
    assert data["identity"] == "IKARET 1102" and data["port"] == path
    assert set(data["readings"]) == {"probe_temperature", "plate_temperature", "stir_speed", "weight"}
    assert data["readings"]["plate_temperature"] == {"value": 22.0, "unit": "°C", "stable": True, "status": "ok"}
    proc.send_signal(sig)
    assert proc.wait(5) == 0
    stderr = proc.stderr.read()
    assert "stopped after" in stderr and "Traceback" not in stderr


def test_probe_the_balance_with_22_character_lines(emulator):
    proc, path = emulator("sartorius", "--identifier", "N")
    probe = chembt("devices", "probe", "--driver", "sartorius", "--port", path)
    assert probe.returncode == 0, probe.stderr
    data = json.loads(probe.stdout)
    assert data["identity"].startswith("BCE224I-1S")
    assert data["readings"]["weight"]["unit"] == "g"


def test_a_device_that_does_not_answer_is_named_within_seconds(emulator):
    proc, path = emulator("ika")  # a hotplate does not speak SBI: it stays silent
    start = time.monotonic()
    probe = chembt("devices", "probe", "--driver", "sartorius", "--port", path, "--timeout", "0.5")
    assert time.monotonic() - start < 5.0
    assert probe.returncode == 4
    assert path in probe.stderr and "ESC x1_" in probe.stderr and "Traceback" not in probe.stderr


def test_emulate_with_faults_and_a_recording(emulator, tmp_path):
    record = tmp_path / "traffic.jsonl"
    proc, path = emulator("ika", "--fault", "drop:IN_NAME", "--record", str(record))
    probe = chembt("devices", "probe", "--driver", "ika", "--port", path)
    assert probe.returncode == 0, probe.stderr  # one dropped reply is retried
    proc.send_signal(signal.SIGINT)
    proc.wait(5)
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    assert [l["data"] for l in lines[:2]] == ["IN_NAME \r\n", "IN_NAME \r\n"]  # asked twice ...
    assert lines[2] == {"t": lines[2]["t"], "dir": "tx", "data": "IKARET \r\n"}  # ... answered once


@pytest.mark.parametrize(
    "args, message",
    [
        (["emulate", "ika", "--fault", "explode"], "fault kind 'explode'"),
        (["emulate", "ika", "--drop-rate", "2"], "--drop-rate 2"),
        (["devices", "probe", "--driver", "ika", "--port", "/dev/no-such-port"], "/dev/no-such-port"),
    ],
)
def test_bad_input_is_a_clear_error(args, message):
    result = chembt(*args)
    assert result.returncode in (2, 4) and message in result.stderr and "Traceback" not in result.stderr
