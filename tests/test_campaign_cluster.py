"""``--address``: the same campaign on an existing Ray cluster (``ray start --head``), with no other change."""

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import ray
from test_campaign_engine import fake_run

from chembt.campaign.driver import run_campaign
from chembt.campaign.spec import load_campaign

pytestmark = pytest.mark.slow
PORT = 6391


@pytest.fixture
def head(tmp_path):
    ray_cli = shutil.which("ray")
    if ray_cli is None:
        pytest.skip("the ray command is not installed")
    proc = subprocess.Popen(
        [ray_cli, "start", "--head", f"--port={PORT}", "--num-cpus=2", "--include-dashboard=false", "--block"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    address = f"127.0.0.1:{PORT}"
    deadline = time.monotonic() + 120
    while True:  # the head answers once its GCS is up
        probe = subprocess.run([ray_cli, "status", f"--address={address}"], capture_output=True, text=True)
        if probe.returncode == 0:
            break
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.fail(f"ray start --head did not come up: {probe.stderr[-500:]}")
        time.sleep(2)
    yield address
    if ray.is_initialized():
        ray.shutdown()
    os.killpg(proc.pid, signal.SIGTERM)  # ray start --block stops what it started
    proc.wait(60)
    current = "/tmp/ray/ray_current_cluster"  # ray start leaves its address behind; it is ours
    if os.path.exists(current) and Path(current).read_text().strip().endswith(f":{PORT}"):
        os.remove(current)


def test_the_same_campaign_on_an_existing_cluster(head, tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(
        "name: fake\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  seeds: [0, 2]\n", encoding="utf-8"
    )
    outcome = run_campaign(load_campaign(path), out=tmp_path / "out", address=head, task=fake_run, report=False)
    assert outcome.ran == 2 and outcome.exit_code == 0
    assert {r["host"] for r in outcome.rows} == {"here"}  # what the task sent back, written by the driver
    assert all((tmp_path / "out" / r["record"] / "summary.json").is_file() for r in outcome.rows)
