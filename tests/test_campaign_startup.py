"""``chembt campaign --help`` and ``chembt campaign status`` start without the simulator.

The faulted-run entry (chembt.cli.faultrun) needs the simulator and ``chembt run``; the
campaign's front door does not, so importing it must not pull in pybullet, chembt.sim, or
chembt run's planner and perception. Checked in a fresh interpreter, on sys.modules.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent  # where chembt imports from (an editable install)

HEAVY = ("pybullet", "chembt.sim", "chembt.cli.run", "chembt.campaign.faultrun", "chembt.motion.planner")
PROBE = """
import contextlib, io, json, sys
from chembt.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        code = main({argv!r})
    except SystemExit as exc:
        code = exc.code
print(json.dumps({{"code": code, "loaded": sorted(m for m in {heavy!r} if m in sys.modules)}}))
"""


@pytest.mark.parametrize("argv", [["campaign", "--help"], ["campaign", "status", "no-such-campaign-folder"]])
def test_the_campaign_command_starts_without_the_simulator(argv):
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(argv=argv, heavy=HEAVY)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=True,
    )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["code"] in (0, 2)  # help, or a folder that is not a campaign's (exit 2)
    assert result["loaded"] == [], f"chembt {' '.join(argv)} imports {result['loaded']}"


def test_the_faulted_run_entry_is_where_the_workers_start_it():
    from chembt.campaign.runs import FAULT_RUNNER

    done = subprocess.run(
        [sys.executable, "-m", FAULT_RUNNER, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )
    assert done.returncode == 0 and "--fault-device" in done.stdout


@pytest.mark.parametrize("argv", [["--help"], []])
def test_chembt_help_lists_every_subcommand_though_ray_and_sila2_both_use_protobuf(argv):
    """``chembt --help`` imports every subcommand: campaign's Ray and sila's sila2 in one process."""
    done = subprocess.run(
        [sys.executable, "-m", "chembt", *argv], capture_output=True, text=True, timeout=120, cwd=ROOT, check=False
    )
    assert done.returncode == (0 if argv else 2), done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert all(name in done.stdout for name in ("validate", "run", "campaign", "sila"))
