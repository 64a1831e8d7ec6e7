"""The campaign engine on a local Ray: results as they finish, a crash or a dead worker retried once and then
reported failed with its reason, a run past its wall-clock limit cancelled; and the driver's store on top of it:
one record per run, results.csv, resume that runs only what is missing, status."""

import json
import os
import signal
import sys
import time

import pytest
import ray

from chembt.campaign.driver import print_status, run_campaign
from chembt.campaign.engine import Engine, Job
from chembt.campaign.runs import RunCrashed
from chembt.campaign.spec import load_campaign
from chembt.campaign.store import COLUMNS, read_csv
from chembt.chemistry import solubility_g_per_100g

ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import this test module


def double(x):
    return 2 * x


def raises(x):
    raise ValueError(f"bad input {x}")


def kills_its_worker(x):
    os.kill(os.getpid(), signal.SIGKILL)


def crashes_once(marker):
    """Dies the first time (its worker killed), succeeds the second."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return "second attempt"


def sleeps(s):
    time.sleep(s)
    return s


@pytest.fixture(scope="module")
def engine():
    with Engine(workers=2) as e:
        yield e


def test_jobs_run_in_workers_with_one_retry_and_a_time_limit(engine, tmp_path):
    jobs = [
        Job("ok", double, (21,)),
        Job("raises", raises, (3,)),
        Job("killed", kills_its_worker, (0,)),
        Job("once", crashes_once, (str(tmp_path / "marker"),)),
        Job("slow", sleeps, (60,), timeout_s=3.0),
    ]
    results = {r.key: r for r in engine.run(jobs)}
    assert results["ok"].ok and results["ok"].value == 42 and results["ok"].attempts == 1
    raised = results["raises"]
    assert not raised.ok and raised.attempts == 2 and "ValueError: bad input 3" in raised.error
    assert "bad input 3" in raised.first_error
    killed = results["killed"]
    assert not killed.ok and killed.attempts == 2 and "worker process died" in killed.error
    once = results["once"]
    assert (
        once.ok and once.value == "second attempt" and once.attempts == 2 and "worker process died" in once.first_error
    )
    slow = results["slow"]
    assert not slow.ok and slow.timed_out and slow.attempts == 1 and "timed out after 3 s" in slow.error
    assert slow.wall_s < 30
    assert engine.stats.retried == 3


def test_stopping_early_cancels_the_jobs_in_flight(engine):
    t0 = time.perf_counter()
    for result in engine.run([Job("fast", double, (1,)), Job("slow", sleeps, (120,), fresh_process=False)]):
        assert result.key == "fast"
        break  # what Ctrl-C does to the loop: the generator closes and cancels what is still running
    assert time.perf_counter() - t0 < 60
    assert [r.value for r in engine.run([Job("after", double, (2,))])] == [4]  # the engine goes on


# -- the driver and the store, with a task that writes a record as chembt run does ----------------------------
def fake_run(payload, timeout_s):
    """A run's outcome without the simulator: seed 1 crashes every time; the others are done."""
    if payload["seed"] == 1:
        raise RunCrashed("chembt run crashed (killed by signal 9, no summary.json): deliberately")
    summary = {
        "outcome": "done",
        "reason": "every step finished",
        "sim_time_s": 100.0 + payload["seed"],
        "wall_time_s": 1.5,
        "results": {
            "solubility_g_per_100g": 36.0,
            "temperature_c": 21.0,
            "literature_g_per_100g": 35.97,
            "error_pct": 0.08,
            "solubility": {"solute": "nacl", "solute_g": 12.0, "water_g": 33.3},
        },
        "simulation": {  # as chembt run writes it after a simulated run (chembt.sim.truth)
            "seed": payload["seed"],
            "parameters": {"thermal": {"probe_offset_c": 0.2}},
            "truth": {"solubility_g_per_100g": solubility_g_per_100g("nacl", 21.0 - 0.2), "temperature_c": 20.8},
        },
    }
    events = "\n".join(json.dumps({"t": float(i), "kind": "status"}) for i in range(3))
    events += "\n" + json.dumps({"t": 3.0, "kind": "plan", "parameters": {"thermal": {"probe_offset_c": 0.2}}}) + "\n"
    return {
        "exit_code": 0,
        "timed_out": False,
        "summary": summary,
        "stderr_tail": "",
        "peak_rss_mib": 300.0,
        "wall_time_s": 1.6,
        "host": "here",
        "files": {"summary.json": json.dumps(summary).encode(), "events.jsonl": events.encode()},
    }


def test_store_results_csv_resume_and_status(engine, tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text(
        "name: fake\nruns:\n  experiments: [trees/solubility_nacl.xdl]\n  seeds: [0, 1, 2]\n", encoding="utf-8"
    )
    spec = load_campaign(path)
    out = tmp_path / "out"
    first = run_campaign(spec, out=out, task=fake_run, report=False)
    assert first.ran == 3 and first.exit_code == 1
    assert len(first.status.done) == 2 and len(first.status.failed) == 1 and not first.status.pending
    rows = {r["seed"]: r for r in first.rows}
    assert rows[1]["outcome"] == "failed" and rows[1]["attempts"] == 2 and "deliberately" in rows[1]["reason"]
    assert (out / "runs" / f"{rows[1]['run_id']}.attempt1" / "failure.txt").is_file()  # the first attempt's reason
    assert rows[0]["ok"] and rows[0]["record_complete"] and rows[0]["solute"] == "nacl"
    # the simulator's truth: the solubility at the probe's reading less its offset
    assert rows[0]["truth_g_per_100g"] == pytest.approx(solubility_g_per_100g("nacl", 21.0 - 0.2), abs=1e-3)
    assert rows[0]["truth_g_per_100g"] != pytest.approx(solubility_g_per_100g("nacl", 21.0), abs=1e-3)
    record = out / rows[0]["record"]
    assert json.loads((record / "summary.json").read_text())["outcome"] == "done"
    table = read_csv(out / "results.csv")
    assert list(table[0])[: len(COLUMNS)] == list(COLUMNS) and len(table) == 3
    assert {t["outcome"] for t in table} == {"done", "failed"}
    assert json.loads(table[0]["parameters"] or "{}") == {}

    # a run cut short (no result.json) and nothing else runs again
    done_ids = sorted(first.status.done)
    kept = out / "runs" / done_ids[1] / "result.json"
    stamp = kept.stat().st_mtime_ns
    (out / "runs" / done_ids[0] / "result.json").unlink()
    again = run_campaign(spec, out=out, task=fake_run, report=False)
    assert again.ran == 1 and kept.stat().st_mtime_ns == stamp
    assert len(again.status.done) == 2 and len(again.status.failed) == 1
    # failed runs are finished too; --retry-failed runs them again
    assert run_campaign(spec, out=out, task=fake_run, report=False).ran == 0
    assert run_campaign(spec, out=out, task=fake_run, report=False, retry_failed=True).ran == 1

    capsys.readouterr()
    assert print_status(out) == 1
    text = capsys.readouterr().out
    assert "2 done, 1 failed, 0 pending of 3 runs" in text and "deliberately" in text
