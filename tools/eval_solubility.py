#!/usr/bin/env python3
"""The paper's solubility measurements (its Table II) on the simulated lab.

For NaCl, sucrose and alum, ``--trials`` seeded runs of the procedure: the solute beaker
and the water beaker stand on the precision balance, the dish (with its stir bar) on the
hotplate. The robot pours the solute into the dish (the pour skill on the hotplate's
scale) and weighs what left the beaker by difference on the balance; then, round after
round, it pours an increment of water (the pour skill, with the increment the
solubility procedure asks for), puts the beaker back on the balance, stirs, looks at
the dish from above and measures the turbidity (the observe_turbidity skill, which
weighs the water added by difference and decides "dissolved"). Set-up motions are
scripted (this evaluates the procedure, not the planner). Solubility = solute / water x
100 at the probe's temperature, against chembt.chemistry's literature value (alum on the
paper's basis: hydrate per 100 g of added water). Each run is a job of the campaign engine in a
fresh worker process (chembt.campaign.engine: Ray, ``--jobs`` workers, or ``--address``).

    python3 tools/eval_solubility.py [--trials 5] [--seed 0] [--jobs 1] [--json OUT]
        [--solutes nacl,sucrose,alum] [--no-prior] [--stir-s 120]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from chembt.campaign.engine import Engine, Job  # noqa: E402
from chembt.resources import DEFAULT_LAB, tree_file  # noqa: E402
from tools.eval_pouring import hold_over  # noqa: E402

SOLUTES = {  # solute: (its beaker, stock g, g poured into the dish)
    "nacl": ("nacl_beaker", 40.0, 12.0),  # ~33 g of water: the last ~2 g water step is a few % of it
    "sucrose": ("sucrose_beaker", 60.0, 40.0),  # ~20 g of water (the syrup fills the dish to ~45 mL)
    "alum": ("alum_beaker", 30.0, 4.0),  # ~34 g of water
}
DT = 0.01
MAX_ROUNDS = 40


def lab_for(solute: str, workdir: Path):
    """paper_lab with the solute's beaker beside the water beaker on the balance, the dish empty."""
    from chembt.world.layout import load_lab

    data = yaml.safe_load(tree_file(DEFAULT_LAB).read_text(encoding="utf-8"))
    by_id = {v["id"]: v for v in data["vessels"]}
    beaker, stock, _ = SOLUTES[solute]
    by_id["water_beaker"]["pose"] = {"xy": [0.43, 0.30]}
    by_id[beaker]["stands_on"] = "balance"
    by_id[beaker]["pose"] = {"xy": [0.57, 0.27]}
    by_id[beaker]["contents"] = {solute: f"{stock:g} g"}
    by_id["dish"].pop("contents", None)
    path = workdir / f"eval_solubility_{solute}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return load_lab(path)


def run_skill(backend, skill, limit_s: float = 900.0):
    """Tick a skill on the simulated clock until it finishes; its final status."""
    import py_trees

    skill.setup()
    start = backend.clock.now()
    while True:
        skill.tick_once()
        if skill.status != py_trees.common.Status.RUNNING:
            return skill.status
        backend.step(DT)
        if backend.clock.now() - start > limit_s:
            skill.stop(py_trees.common.Status.INVALID)
            raise RuntimeError(f"{skill.name} still running after {limit_s:g} s")


def put_back(backend, vessel_id: str, T_grasp: np.ndarray) -> None:
    """Scripted: carry the held vessel back above where it was grasped, lower it, let go, retreat."""
    from chembt.sim.scripted import joint_move, release_and_retreat, solve_ik

    above = T_grasp.copy()
    above[2, 3] += 0.15
    joint_move(backend, solve_ik(backend, above), 0.4)
    down = T_grasp.copy()
    down[2, 3] += 0.002
    joint_move(backend, solve_ik(backend, down), 0.2)
    release_and_retreat(backend)
    up = backend.lab.robot.base @ backend.robot.fk(backend.arm.joint_state().positions, "tcp")
    up[2, 3] += 0.12
    joint_move(backend, solve_ik(backend, up), 0.4)


def view_dish(backend, height: float = 0.28) -> None:
    """Scripted: the in-hand camera above the dish, looking straight down."""
    from chembt.sim.scripted import joint_move, solve_ik

    dish = backend.truth.vessel_pose("dish")[:3, 3]
    cam = backend.lab.camera
    last = None
    for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2):
        c, s = np.cos(yaw), np.sin(yaw)
        T_cam = np.eye(4)
        T_cam[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.0, -1.0, -1.0])
        T_cam[:3, 3] = dish + [0.0, 0.0, height]
        T_tcp = T_cam @ np.linalg.inv(cam.T_link_camera)
        try:
            joint_move(backend, solve_ik(backend, T_tcp), 0.5)
            return
        except RuntimeError as exc:
            last = exc
    raise RuntimeError(f"set-up: no view of the dish ({last})")


def one_run(solute: str, seed: int, workdir: Path, prior: bool, stir_s: float, verbose: bool = False) -> dict:
    from chembt.bt.skill import SkillContext, clear_blackboard
    from chembt.chemistry import solubility_g_per_100g
    from chembt.procedures import error_pct
    from chembt.sim import SimBackend
    from chembt.sim.scripted import side_grasp_tcp
    from skills.observe_turbidity import ObserveTurbidity, start_solubility
    from skills.pour import Pour
    from skills.stir import Stir
    from skills.weigh import Weigh

    lab = lab_for(solute, workdir)
    beaker, _, solute_target = SOLUTES[solute]
    clear_blackboard()
    wall = time.time()
    with SimBackend(lab, seed=seed) as backend:
        ctx = SkillContext(backend=backend, robot=backend.robot, lab=backend.lab)
        hotplate = backend.devices["hotplate"]

        def grasp_pose(vid):
            v = backend.lab.vessels[vid]
            return side_grasp_tcp(backend.truth.vessel_pose(vid), v.radius_m, 0.5 * v.height_m)

        # the solute, weighed by difference on the balance
        run_skill(backend, Weigh("weigh solute stock", {"key": "solute_before"}, ctx))
        T = grasp_pose(beaker)
        direction = hold_over(backend, beaker, "dish")
        hotplate.tare()
        backend.step(4.0)
        if verbose:
            print(f"    weighed {weights_so_far():.2f} g; pouring the solute", file=sys.stderr, flush=True)
        for attempt in range(3):  # a solid leaves in lumps or not at all: top up until the dish has most of it
            run_skill(
                backend,
                Pour(
                    f"pour solute {attempt + 1}",
                    {"vessel": beaker, "target": "dish", "target_g": solute_target, "pour_direction": direction},
                    ctx,
                ),
            )
            if hotplate.read_weight().value >= 0.7 * solute_target:
                break
        put_back(backend, beaker, T)
        run_skill(backend, Weigh("weigh solute stock again", {"key": "solute_after"}, ctx))
        run_skill(backend, Weigh("weigh before the water", {"key": "start"}, ctx))
        import py_trees

        weights = py_trees.blackboard.Blackboard.storage["/procedure/weights"]
        solute_g = weights["solute_before"] - weights["solute_after"]
        observe_args = {
            "vessel": "dish",
            "procedure": "solubility",
            "solute": solute,
            "solute_g": solute_g,
            "balance": "balance",
            "prior": prior,
        }
        rounds, dissolved, status = 0, False, "ok"
        # the procedure, started before the first increment so that the first one is its own
        temperature = hotplate.read_probe_temperature().value
        proc = start_solubility(solute, solute_g, temperature, 0.02, prior)
        storage = py_trees.blackboard.Blackboard.storage
        storage["/procedure/solubility"] = proc
        storage["/procedure/next_increment"] = {"vessel": "dish", "reagent": "water", "g": proc.next_increment_g}
        # the reference look at the dry solute (the milky end of the scale), as a whole run's plan makes it
        view_dish(backend)
        run_skill(backend, ObserveTurbidity("observe the dry solute", observe_args, ctx), limit_s=1800.0)
        while not dissolved and rounds < MAX_ROUNDS:
            rounds += 1
            T = grasp_pose("water_beaker")
            direction = hold_over(backend, "water_beaker", "dish")
            hotplate.tare()
            backend.step(4.0)
            args = {"vessel": "water_beaker", "target": "dish", "pour_direction": direction, "target_g": 2.0}
            run_skill(backend, Pour(f"pour water {rounds}", args, ctx))
            put_back(backend, "water_beaker", T)
            run_skill(
                backend, Stir(f"stir {rounds}", {"vessel": "dish", "speed_rpm": 600.0, "duration_s": stir_s}, ctx)
            )
            view_dish(backend)
            outcome = run_skill(backend, ObserveTurbidity(f"observe {rounds}", observe_args, ctx), limit_s=1800.0)
            dissolved = outcome == py_trees.common.Status.SUCCESS
            if verbose:
                obs = proc.observations[-1] if proc.observations else None
                truth = backend.truth.contents("dish")
                print(
                    f"    round {rounds}: water {obs.water_g if obs else float('nan'):.2f} g (truth {truth['liquid_ml']:.2f} mL), "
                    f"turbidity {obs.turbidity if obs else float('nan'):.1f}, undissolved {truth['solid_g']:.3f} g, "
                    f"next {proc.next_increment_g:.2f} g, t={backend.clock.now():.0f} s, wall {time.time() - wall:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
        proc = storage.get("/procedure/solubility")
        truth_dish = backend.truth.contents("dish")
        spilled = backend.truth.spilled_total_g()
        sim_s = backend.clock.now()
    if not dissolved:
        status = f"not dissolved after {rounds} rounds"
    result = proc.result() if (proc is not None and dissolved) else None
    temperature = (result or {}).get("temperature_c") or 20.0
    literature = solubility_g_per_100g(solute, temperature)
    measured = result["solubility_g_per_100g"] if result else float("nan")
    return {
        "solute": solute,
        "seed": seed,
        "solute_g": round(solute_g, 4),
        "water_g": result["water_g"] if result else None,
        "temperature_c": temperature,
        "solubility_g_per_100g": measured,
        "literature_g_per_100g": round(literature, 3),
        "error_pct": round(error_pct(measured, literature), 3) if result else None,
        "rounds": rounds,
        "status": status,
        "water_interval_g": result["water_interval_g"] if result else None,
        "true_solute_g": round(truth_dish["solid_g"] + truth_dish["dissolved_total_g"], 4),
        "true_water_g": round(truth_dish["liquid_ml"], 4),
        "spilled_g": round(spilled, 4),
        "sim_time_s": round(sim_s, 1),
        "wall_time_s": round(time.time() - wall, 1),
    }


def run_in_tempdir(solute: str, seed: int, prior: bool, stir_s: float, verbose: bool) -> dict:
    """One run in a scratch folder of the worker's own (its lab layout is written there)."""
    with tempfile.TemporaryDirectory(prefix="chembt-solubility-") as tmp:
        return one_run(solute, seed, Path(tmp), prior, stir_s, verbose)


def weights_so_far() -> float:
    import py_trees

    return float(
        py_trees.blackboard.Blackboard.storage.get("/procedure/weights", {}).get("solute_before", float("nan"))
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=5, help="seeded runs per solute (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--solutes", default="nacl,sucrose,alum")
    parser.add_argument("--no-prior", action="store_true", help="no handbook prior: geometric increments from small")
    parser.add_argument("--stir-s", type=float, default=120.0, help="stirring after each increment (s)")
    parser.add_argument("--verbose", action="store_true", help="a line per round")
    parser.add_argument("--jobs", type=int, default=1, help="runs at once: local Ray workers (default 1)")
    parser.add_argument("--address", help="run on the Ray cluster at this address instead (ray start --head)")
    args = parser.parse_args(argv)
    solutes = [s for s in args.solutes.split(",") if s]
    for s in solutes:
        if s not in SOLUTES:
            parser.error(f"unknown solute {s!r} (nacl, sucrose, alum)")
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    configs = [
        (solute, args.seed + k, not args.no_prior, args.stir_s, args.verbose)
        for solute in solutes
        for k in range(args.trials)
    ]
    done = {}
    with Engine(workers=None if args.address else max(1, args.jobs), address=args.address, pythonpath=[ROOT]) as engine:
        for result in engine.run([Job(str(i), run_in_tempdir, config) for i, config in enumerate(configs)]):
            solute, seed = configs[int(result.key)][:2]
            if not result.ok:
                print(f"  {solute} seed {seed}: FAILED {result.error}", file=sys.stderr, flush=True)
                continue
            r = done[int(result.key)] = result.value
            print(
                f"  {solute} seed {r['seed']}: {r['solute_g']:.3f} g in {r['water_g']} g water at {r['temperature_c']} °C -> "
                f"{r['solubility_g_per_100g']:.2f} (lit. {r['literature_g_per_100g']:.2f}, {r['error_pct']} %) "
                f"in {r['rounds']} rounds, {r['wall_time_s']:.0f} s wall",
                file=sys.stderr,
                flush=True,
            )
    results = [done[i] for i in sorted(done)]
    print(
        f"{'solute':8} {'seed':>4} {'solute g':>9} {'water g':>9} {'T °C':>6} {'solubility':>10} {'literature':>10} {'error %':>8} {'rounds':>6}"
    )
    for r in results:
        water = "-" if r["water_g"] is None else f"{r['water_g']:.3f}"
        err = "-" if r["error_pct"] is None else f"{r['error_pct']:.2f}"
        print(
            f"{r['solute']:8} {r['seed']:4d} {r['solute_g']:9.3f} {water:>9} {r['temperature_c']:6.1f} "
            f"{r['solubility_g_per_100g']:10.2f} {r['literature_g_per_100g']:10.2f} {err:>8} {r['rounds']:6d}"
        )
    print()
    for solute in solutes:
        errs = [r["error_pct"] for r in results if r["solute"] == solute and r["error_pct"] is not None]
        done = len(errs)
        n = len([r for r in results if r["solute"] == solute])
        mean = f"{np.mean(errs):.2f} +- {np.std(errs):.2f} %" if errs else "-"
        print(f"  {solute:8}: mean error {mean} ({done}/{n} dissolved)")
    if args.json:
        keys = (
            "solute",
            "seed",
            "solute_g",
            "water_g",
            "temperature_c",
            "solubility_g_per_100g",
            "literature_g_per_100g",
            "error_pct",
        )
        out = [{k: r[k] for k in keys} | {k: v for k, v in r.items() if k not in keys} for r in results]
        args.json.write_text(json.dumps({"results": out}, indent=1) + "\n", encoding="utf-8")
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
