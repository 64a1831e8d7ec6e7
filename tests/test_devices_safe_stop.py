"""An abort's stop commands that fail are reported, never swallowed: the run's outcome, its record and
the command line name each part that may still be on (with its port), and a dead probe is an error,
not "temperature None".

The faults are the emulators' own (chembt.devices.emulators.faults): the IKA driver talks over a
pty to the NAMUR emulator with its standalone model, on the run's clock.
"""

from __future__ import annotations

import json
import time

import pytest
import test_devices_run_faults

from chembt.bt.record import read_events
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.capabilities import StopFailure
from chembt.cli import main
from chembt.devices.emulators import Fault
from chembt.errors import DeviceError
from chembt.resources import tree_file
from chembt.testing.fakes import FakeBackend
from chembt.testing.runner import run_skill
from chembt.world.layout import load_lab
from skills.observe_turbidity import ObserveTurbidity

rig = test_devices_run_faults.rig  # the fixture: a FakeBackend whose hotplate is the IKA driver on a faulty emulator


def dead_link() -> Fault:
    """The line cut at the 9th probe reading (a new rule each time: a rule counts what it has seen)."""
    return Fault("disconnect", "IN_PV_1", after=8)


def test_an_abort_on_a_dead_link_reports_the_stops_that_could_not_be_sent(rig, tmp_path):
    backend, server, model = rig(dead_link())
    run = run_skill(
        SkillContext(backend=backend),
        "heat",
        {"temperature_c": 40.0, "tolerance": 1.0, "timeout": 600.0},
        record_dir=tmp_path,
    )
    assert run.outcome.outcome == "aborted"
    failures = run.outcome.stop_failures
    assert [(f.label, f.device_id, f.what, f.port) for f in failures] == [
        ("hotplate", "hotplate", "heating", server.path),
        ("hotplate", "hotplate", "stirring", server.path),
    ]
    assert all("connection lost while sending 'STOP_" in f.error for f in failures)
    assert str(failures[0]).startswith(
        f"hotplate hotplate (port {server.path}) may still be heating: stop command failed: "
    )
    assert model.heater_on  # true: the stop never reached it (its watchdog will, test_devices_run_faults)
    stop = [e for e in read_events(tmp_path) if e.get("kind") == "safe_stop"][-1]
    assert [f["what"] for f in stop["failed"]] == ["heating", "stirring"] and "may still be heating" in stop["what"]


def test_a_clean_stop_reports_nothing(rig, tmp_path):
    backend, server, model = rig(Fault("drop", "IN_PV_1", after=5))  # a retry fixes it
    run = run_skill(
        SkillContext(backend=backend),
        "heat",
        {"temperature_c": 30.0, "tolerance": 1.0, "timeout": 600.0},
        record_dir=tmp_path,
    )
    assert run.outcome.outcome == "done" and run.outcome.stop_failures == []
    deadline = time.monotonic() + 2.0  # the emulator acts on STOP_1 on its own thread
    while model.heater_on and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not model.heater_on


def test_each_stop_is_tried_and_each_failure_named(monkeypatch):
    backend = FakeBackend()
    hotplate = backend.devices["hotplate"]
    hotplate.start_heater(), hotplate.start_stirrer()

    def relay_stuck():
        raise DeviceError("hotplate (port fake): STOP_1 not acknowledged")

    monkeypatch.setattr(hotplate, "stop_heater", relay_stuck)
    failures = backend.safe_stop()
    assert [(f.device_id, f.what, f.error) for f in failures] == [
        ("hotplate", "heating", "DeviceError: hotplate (port fake): STOP_1 not acknowledged")
    ]
    assert not hotplate.stirring  # the stirrer's stop still went out after the heater's failed


class StuckArm:
    joint_names = ()

    def stop(self):
        raise DeviceError("arm at 172.16.0.2: no reply to the stop motion")


def test_an_arm_that_does_not_stop_is_reported_and_the_devices_are_still_stopped():
    backend = FakeBackend()
    backend.arm = StuckArm()
    hotplate = backend.devices["hotplate"]
    hotplate.start_heater()
    failures = backend.safe_stop()
    assert [str(f) for f in failures] == [
        "arm arm may still be moving: stop command failed: DeviceError: arm at 172.16.0.2: no reply to the stop motion"
    ]
    assert not hotplate.heating


def test_the_command_line_names_the_device_that_may_still_be_on(rig, tmp_path, capsys, monkeypatch):
    import chembt.cli.run as run_module

    backend, server, _model = rig(dead_link())
    monkeypatch.setattr(run_module, "make_backend", lambda args, lab, robot_name: backend)
    plan = {
        "experiment": "dead link",
        "lab": "paper_lab",
        "robot": "panda7",
        "seed": 0,
        "goals": [
            {
                "step": 0,
                "description": "heat",
                "items": [{"type": "action", "name": "heat", "args": {"temperature_c": 40, "device": "hotplate"}}],
            }
        ],
    }
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    code = main(["run", str(tmp_path / "plan.json"), "--no-perception", "--record", str(tmp_path / "rec")])
    out, err = capsys.readouterr()
    assert code == 4 and "Traceback" not in err, out + err
    assert f"warning: hotplate hotplate (port {server.path}) may still be heating: stop command failed: " in err
    assert f"warning: hotplate hotplate (port {server.path}) may still be stirring: stop command failed: " in err
    assert "aborted safely" not in err and "some stop commands failed" in err


def test_a_dead_probe_is_an_error_not_a_temperature_of_none():
    clear_blackboard()
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    backend = FakeBackend()
    skill = ObserveTurbidity(
        "observe", {"vessel": "dish", "procedure": "solubility"}, SkillContext(backend=backend, lab=lab)
    )
    assert skill.temperature() == pytest.approx(22.0)
    backend.devices["hotplate"].fail_reads = True
    with pytest.raises(DeviceError, match="no reply to probe_temperature"):
        skill.temperature()
    del backend.devices["hotplate"]  # a lab without a temperature controller: no temperature, honestly
    assert skill.temperature() is None


def test_stop_failure_is_plain_data():
    failure = StopFailure("hotplate", "ika", "heating", "DeviceError: gone", "/dev/ttyUSB0")
    assert (
        str(failure) == "hotplate ika (port /dev/ttyUSB0) may still be heating: stop command failed: DeviceError: gone"
    )
    assert failure.as_json() == {
        "label": "hotplate",
        "device": "ika",
        "port": "/dev/ttyUSB0",
        "what": "heating",
        "error": "DeviceError: gone",
    }
