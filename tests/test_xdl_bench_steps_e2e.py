"""End to end in simulation on the paper bench: one XDL file with every step this bench executes.

trees/bench_steps_alum.xdl: AddSolid by amount, Transfer, Add, StartHeatChill, StartStir,
Repeat of Wait, StopStir, Dissolve (heated), HeatChill, HeatChillToTemp, Stir, StopHeatChill,
Recrystallize, a Loop ended by its Monitor, and Crystallize, in one run.
"""

import json
import subprocess
import sys

import pytest

from chembt.resources import tree_file


@pytest.mark.slow
def test_every_executable_step_runs_on_the_simulated_paper_bench(tmp_path):
    record = tmp_path / "rec"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "chembt",
            "run",
            str(tree_file("bench_steps_alum.xdl")),
            "--record",
            str(record),
            "--max-sim-time",
            "7200",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    check_record(record)


def check_record(record):
    """What the run did, from its record: every step's action, in order, with its figures."""
    summary = json.loads((record / "summary.json").read_text())
    assert summary["outcome"] == "done"
    events = [json.loads(line) for line in (record / "events.jsonl").read_text().splitlines()]

    def of(kind):
        return [e for e in events if e["kind"] == kind]

    pours = [(e["vessel"], e["target"], e["target_g"]) for e in of("pour_done")]
    # 6.3 mmol x 474.39 g/mol of alum; the Transfer's, the Add's and the Dissolve's 2 mL, the Recrystallize's 10 mL of water
    water = [("water_beaker", "dish", pytest.approx(g)) for g in (1.996, 1.996, 1.996, 9.98)]
    assert pours == [("alum_beaker", "dish", pytest.approx(2.9887, abs=1e-3))] + water
    # each pour near its target: the dish scale reads whole grams, and a small dose may overshoot by half a gram
    assert all(abs(e["reading_g"] - e["target_g"]) < 1.5 for e in of("pour_done"))
    # the alum weighed by difference, unless the planner found no room on the balance in its time (then: the pour's reading)
    assert [e["key"] for e in of("weight")] in ([], ["solid:potassium alum:before", "solid:potassium alum:after"])
    assert [e["setpoint_c"] for e in of("heat_start")][:5] == [
        35.0,
        35.0,
        35.0,
        35.0,
        60.0,
    ]  # StartHeatChill, Dissolve, HeatChill, HeatChillToTemp, Recrystallize
    assert [e["speed_rpm"] for e in of("stir_start")][:2] == [200.0, 300.0] and of(
        "stir_stop"
    )  # StartStir ... StopStir
    assert len(of("heat_stop")) >= 3  # StopHeatChill; Recrystallize and Crystallize switch the heater off to cool
    recrystallisation = summary["results"]["recrystallisation"]
    assert recrystallisation["dissolved_hot"] and recrystallisation["crystals_observed"]
    # crystals come on cooling, below the temperature it was judged dissolved at: the 16 mL outlast the water
    # the open dish loses while it stands hot (about 25 g/h at 60 °C)
    assert recrystallisation["crystals_at_c"] < recrystallisation["dissolved_at_c"] - 5.0
    assert len(of("loop_done")) == 4  # dissolved hot, crystals, then the Loop's and the Crystallize's look at them
