#!/usr/bin/env python3
"""The paper's pouring evaluation (its Fig. "Evaluation of pouring error") on the simulated lab.

For each material (water from the water beaker, salt from a beaker of NaCl), controller
(the shaping-function controller and the PD baseline), scale (the IKA's built-in scale,
1 g and about 3 s late, under the Petri dish; or the precision balance under a receiving
beaker) and target (10-50 g), ``--trials`` seeded runs: the robot grasps the source, holds
it over the target (scripted set-up motions: this evaluates the pour, not the planner),
tares, and runs the ``pour`` skill. The poured mass is the simulator's truth of what landed
in the target; the skill only ever saw the scale. Each pour runs in a fresh worker process
of the campaign engine (chembt.campaign.engine: Ray, ``--jobs`` workers, or ``--address``).

    python3 tools/eval_pouring.py [--trials 10] [--seed 0] [--jobs 1] [--json OUT] [--plot OUT.png]
        [--materials water,salt] [--controllers shaping,pd] [--scales ika,balance]
        [--targets 10,20,30,40,50]

The simulator disagrees with the controllers per seed (chembt.sim.flow.draw_pour_mismatch:
the IKA's delay in 2-5 s, spout shapes, a wall film, a drip down the outside of the lip);
each row records the seed's true delay beside the one the controller measured.

Prints a table (mean error +- std, mean relative error, mean time) and, where asked, draws
the figure (``--plot PATH``, or next to ``--json`` as the same name with .png): bars of the
error, a line of the relative error, error bars of the standard deviation.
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

SOURCES = {"water": "water_beaker", "salt": "nacl_beaker"}
SALT_STOCK_G = 90.0  # the salt beaker is filled for the evaluation (50 g must leave it)
RECEIVER = "receiver"  # the beaker on the balance in the balance runs
DT = 0.01


def lab_for(scale: str, material: str, workdir: Path):
    """paper_lab with the target on the chosen scale: the dish on the IKA, or a beaker on the balance."""
    from chembt.world.layout import load_lab

    data = yaml.safe_load(tree_file(DEFAULT_LAB).read_text(encoding="utf-8"))
    vessels = data["vessels"]
    by_id = {v["id"]: v for v in vessels}
    by_id["nacl_beaker"]["contents"] = {"nacl": f"{SALT_STOCK_G:g} g"}
    if scale == "balance":
        water = by_id["water_beaker"]
        water.pop("stands_on", None)
        water["pose"] = {"xy": [0.40, 0.12]}  # on the table beside the balance
        vessels.append(
            {
                "id": RECEIVER,
                "kind": "beaker",
                "radius": "55 mm",
                "height": "80 mm",
                "wall": "2 mm",
                "capacity": "700 mL",
                "max_carry": "0 mL",
                "tag": {"id": 9, "size": "25 mm"},
                "stands_on": "balance",
            }
        )
    path = workdir / f"eval_pouring_{scale}_{material}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return load_lab(path)


def hold_over(backend, source: str, target: str, tilt: float | None = None, clearance: float = 0.05):
    """Scripted set-up: grasp ``source`` from the side, lift it, hold it upright where its lip,
    once tilted by about ``tilt`` (the wrist turning negative), is over ``target``'s centre.

    Returns the pour direction (the sign of the wrist velocity that tilts the lip down).
    """
    from chembt.sim.scripted import approach_and_close, joint_move, side_grasp_tcp, solve_ik

    v = backend.lab.vessels[source]
    T = side_grasp_tcp(backend.truth.vessel_pose(source), v.radius_m, 0.5 * v.height_m)
    # turn the wrist up first, empty-handed, so that the grasp keeps room to turn it down for the pour
    q = backend.arm.joint_state().positions.copy()
    q[-1] = backend.robot.upper[-1] - 0.3
    joint_move(backend, q, 0.8)
    approach_and_close(backend, T)
    if not backend.gripper.holding():
        raise RuntimeError(f"set-up: the grasp of {source} failed ({backend.truth.last_grasp()})")
    lift = T.copy()
    lift[2, 3] += 0.15
    joint_move(backend, solve_ik(backend, lift), 0.4)
    base = backend.lab.robot.base
    T_tcp_vessel = np.linalg.inv(
        base @ backend.robot.fk(backend.arm.joint_state().positions, "tcp")
    ) @ backend.truth.vessel_pose(source)
    if tilt is None:
        tilt = 1.05 if v.contents.liquids else 1.5
    t = backend.truth.vessel_pose(target)[:3, 3]
    tv = backend.lab.vessels[target]
    over = lift.copy()
    over[:3, 3] = [t[0], t[1], t[2] + tv.height_m + clearance + 0.5 * v.height_m]
    rim = np.array(
        [
            [v.radius_m * np.cos(a), v.radius_m * np.sin(a), v.height_m, 1.0]
            for a in np.linspace(0, 2 * np.pi, 72, endpoint=False)
        ]
    )
    for _ in range(3):  # move the upright pose until the tilted lip is over the target's centre
        q = _with_room(backend, over, tilt)
        q_tilted = q.copy()
        q_tilted[-1] -= tilt
        T_vessel = base @ backend.robot.fk(q_tilted, "tcp") @ T_tcp_vessel
        points = (T_vessel @ rim.T).T
        lip = points[int(np.argmin(points[:, 2]))]
        over[:2, 3] += t[:2] - lip[:2]
    joint_move(backend, _with_room(backend, over, tilt), 0.4)
    return -1.0


def _with_room(backend, T_world_tcp: np.ndarray, tilt: float) -> np.ndarray:
    """An IK solution for the hold pose whose wrist can still turn ``tilt`` + margin negative."""
    robot = backend.robot
    target = np.linalg.inv(backend.lab.robot.base) @ T_world_tcp
    seed = backend.arm.joint_state().positions.copy()
    best = None
    for q in robot.ik(target, "tcp", q_seed=seed, n_solutions=6, timeout=1.0, rng=0):
        # a joint-space move far from here would swing (and tip) the held vessel on the way
        swing = float(np.abs(q[1:] - seed[1:]).sum())
        room = q[-1] - robot.lower[-1]
        score = swing + (10.0 if room < tilt + 0.3 else 0.0)
        if best is None or score < best[0]:
            best = (score, q)
    if best is None:
        raise RuntimeError(f"set-up: no IK for the hold pose at {np.round(T_world_tcp[:3, 3], 3).tolist()}")
    return best[1]


def _axis_in_tcp(backend) -> np.ndarray:
    R = (backend.lab.robot.base @ backend.robot.fk(backend.arm.joint_state().positions, "tcp"))[:3, :3]
    return R.T @ np.array([0.0, 0.0, 1.0])


def one_pour(
    material: str,
    controller: str,
    scale: str,
    target_g: float,
    seed: int,
    workdir: Path,
    trace: bool = False,
    calibrated: bool = False,
) -> dict:
    """One seeded pour; ``calibrated``: the scale's layout entry carries the bench's delay (``calibration:
    {delay}``), as a user who timed it once with a stopwatch would store it (the seed's delay to 0.1 s)."""
    import py_trees

    from chembt.bt.skill import SkillContext, clear_blackboard
    from chembt.sim import SimBackend
    from skills.pour import Pour

    lab = lab_for(scale, material, workdir)
    source = SOURCES[material]
    target = "dish" if scale == "ika" else RECEIVER
    clear_blackboard()
    with SimBackend(lab, seed=seed) as backend:
        direction = hold_over(backend, source, target)
        device = backend.devices["hotplate" if scale == "ika" else "balance"]
        true_delay = backend.parameters["ika_scale" if scale == "ika" else "balance"]["delay_s"]
        if calibrated:
            backend.lab.devices[device.device_id].calibration = {"delay_s": round(true_delay, 1)}
        device.tare()
        backend.step(4.0 if scale == "ika" else 1.5)
        before = backend.truth.contents(target)["mass_g"]
        # what the robot believes is in the source: the layout's nominal contents
        context = SkillContext(backend=backend, robot=backend.robot, lab=backend.lab)
        skill = Pour(
            "pour",
            {
                "vessel": source,
                "target": target,
                "target_g": target_g,
                "controller": controller,
                "pour_direction": direction,
                "scale": device.device_id,
            },
            context,
        )
        skill.setup()
        start = backend.clock.now()
        status = py_trees.common.Status.RUNNING
        phases: list[list] = []  # [phase, from s, to s, reading g at the end, predicted g at the end]
        while status == py_trees.common.Status.RUNNING:
            skill.tick_once()
            status = skill.status
            cmd = getattr(skill, "_command", None)
            if trace and cmd is not None:
                now = round(backend.clock.now() - start, 2)
                if not phases or phases[-1][0] != cmd.phase:
                    phases.append([cmd.phase, now, now, cmd.reading_g, cmd.predicted_g])
                phases[-1][2:] = [now, round(cmd.reading_g, 2), round(cmd.predicted_g, 2)]
            backend.step(DT)
            if backend.clock.now() - start > 200.0:
                break
        elapsed = backend.clock.now() - start
        backend.step(3.0)  # let what was in the air land
        poured = backend.truth.contents(target)["mass_g"] - before
        spilled = backend.truth.spilled_total_g()
        delay = getattr(skill.controller, "delay", None)
    error = poured - target_g
    row = {
        "material": material,
        "controller": controller,
        "scale": scale,
        "target_g": target_g,
        "poured_g": round(poured, 4),
        "error_g": round(error, 4),
        "rel_error_pct": round(100.0 * abs(error) / target_g, 3),
        "time_s": round(elapsed, 3),
        "seed": seed,
        "calibrated": calibrated,
        "status": status.name.lower(),
        "spilled_g": round(spilled, 4),
        "scale_delay_s": round(true_delay, 3),
        "measured_delay_s": None if delay is None or not delay.known else round(delay.value, 3),
    }
    if trace:
        row["phases"] = phases
        ctrl = skill.controller
        row["bursts"] = [
            [
                round(b.start - start, 2),
                round(b.from_tilt, 3),
                round(b.from_tilt + b.amplitude, 3),
                round(b.hold_s, 2),
                round(b.end - start, 2),
            ]
            for b in getattr(ctrl, "bursts", [])
        ]
        pred = getattr(ctrl, "predictor", None)
        if pred is not None:
            row["law"] = {
                "gain": pred.gain,
                "exponent": pred.exponent,
                "offset_rad": pred.offset_rad,
                "delay_s": pred.delay_s,
                "onset": ctrl.model.onset_tilt(),
                "fill_ml": ctrl.model.fill_ml,
                "radius": ctrl.model.radius_m,
            }
    return row


def summarise(results: list[dict]) -> list[dict]:
    groups: dict = {}
    for r in results:
        groups.setdefault((r["material"], r["controller"], r["scale"], r["target_g"]), []).append(r)
    rows = []
    for (material, controller, scale, target), rs in sorted(groups.items()):
        err = np.array([r["error_g"] for r in rs])
        rel = np.array([r["rel_error_pct"] for r in rs])
        tt = np.array([r["time_s"] for r in rs])
        rows.append(
            {
                "material": material,
                "controller": controller,
                "scale": scale,
                "target_g": target,
                "n": len(rs),
                "error_mean_g": float(err.mean()),
                "error_std_g": float(err.std()),
                "rel_error_mean_pct": float(rel.mean()),
                "rel_error_std_pct": float(rel.std()),
                "time_mean_s": float(tt.mean()),
                "time_max_s": float(tt.max()),
            }
        )
    return rows


def print_table(rows: list[dict], results: list[dict]) -> None:
    print(
        f"{'material':8} {'ctrl':8} {'scale':8} {'target':>6} {'n':>3} {'error g':>15} {'rel err %':>15} {'time s':>8}"
    )
    for r in rows:
        print(
            f"{r['material']:8} {r['controller']:8} {r['scale']:8} {r['target_g']:6.0f} {r['n']:3d} "
            f"{r['error_mean_g']:+7.2f} +- {r['error_std_g']:5.2f} {r['rel_error_mean_pct']:7.2f} +- {r['rel_error_std_pct']:5.2f} "
            f"{r['time_mean_s']:8.1f}"
        )
    print()
    print("overall (all targets):")
    keys = sorted({(r["material"], r["controller"], r["scale"]) for r in results})
    for m, c, s in keys:
        rs = [r for r in results if (r["material"], r["controller"], r["scale"]) == (m, c, s)]
        rel = np.array([r["rel_error_pct"] for r in rs])
        err = np.array([abs(r["error_g"]) for r in rs])
        fifty = [r["time_s"] for r in rs if r["target_g"] == 50]
        t50 = f"{np.mean(fifty):.1f} s" if fifty else "-"
        print(
            f"  {m:6} {c:8} {s:8}: |error| {err.mean():.2f} +- {err.std():.2f} g, relative error {rel.mean():.2f} +- {rel.std():.2f} %, "
            f"50 g in {t50}"
        )


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = sorted({(r["material"], r["scale"]) for r in rows})
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
    for ax, (material, scale) in zip(axes[0], panels):
        sel = [r for r in rows if r["material"] == material and r["scale"] == scale]
        controllers = sorted({r["controller"] for r in sel}, key=lambda c: c != "shaping")
        targets = sorted({r["target_g"] for r in sel})
        width = 8.0 / max(len(controllers), 1)
        ax2 = ax.twinx()
        for i, c in enumerate(controllers):
            rs = {r["target_g"]: r for r in sel if r["controller"] == c}
            xs = np.array(targets) + (i - (len(controllers) - 1) / 2) * width
            ax.bar(
                xs,
                [rs[t]["error_mean_g"] for t in targets],
                width * 0.9,
                yerr=[rs[t]["error_std_g"] for t in targets],
                capsize=3,
                label=f"{c}: error",
                alpha=0.75,
            )
            ax2.errorbar(
                targets,
                [rs[t]["rel_error_mean_pct"] for t in targets],
                yerr=[rs[t]["rel_error_std_pct"] for t in targets],
                marker="o",
                capsize=3,
                label=f"{c}: relative error",
                linestyle="-" if c == "shaping" else "--",
            )
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_xlabel("target (g)")
        ax.set_ylabel("error: poured - target (g)")
        ax2.set_ylabel("relative error (%)")
        ax.set_title(f"{material}, {'IKA scale (1 g, 2-5 s late)' if scale == 'ika' else 'precision balance'}")
        ax.set_xticks(targets)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize="x-small", loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pour_in_tempdir(
    material: str, controller: str, scale: str, target: float, seed: int, trace: bool = False, calibrated: bool = False
) -> dict:
    """One pour in a scratch folder of the worker's own (its lab layout is written there)."""
    with tempfile.TemporaryDirectory(prefix="chembt-pour-") as tmp:
        return one_pour(material, controller, scale, target, seed, Path(tmp), trace, calibrated)


def print_phases(r: dict) -> None:
    """The controller's phase timeline of one pour (``--trace``): where its time went."""
    print(f"{r['material']} {r['scale']} {r['target_g']:g} g seed {r['seed']} (true delay {r['scale_delay_s']} s):")
    for phase, t0, t1, reading, predicted in r["phases"]:
        print(
            f"  {t0:6.2f}-{t1:6.2f} s {t1 - t0:5.2f} s  {phase:8} reading {reading:7.2f} g  predicted {predicted:7.2f} g"
        )
    for b in r.get("bursts", []):
        print(f"  burst from {b[0]:.2f} s: tilt {b[1]:.3f} -> {b[2]:.3f} rad, hold {b[3]:.2f} s, to {b[4]:.2f} s")
    if "law" in r:
        print("  law", r["law"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=10, help="seeded runs per configuration (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    parser.add_argument(
        "--plot",
        "--png",
        dest="plot",
        type=Path,
        default=None,
        help="draw the figure here (default: beside --json, as its name with .png; none without either)",
    )
    parser.add_argument("--materials", default="water,salt")
    parser.add_argument("--controllers", default="shaping,pd")
    parser.add_argument("--scales", default="ika,balance")
    parser.add_argument("--targets", default="10,20,30,40,50")
    parser.add_argument("--jobs", type=int, default=1, help="pours at once: local Ray workers (default 1)")
    parser.add_argument("--address", help="run on the Ray cluster at this address instead (ray start --head)")
    parser.add_argument("--trace", action="store_true", help="print each pour's controller phase timeline")
    parser.add_argument(
        "--calibrated",
        action="store_true",
        help="the scale's layout entry carries the bench's delay (calibration: {delay}: the seed's, to 0.1 s)",
    )
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    materials = [m for m in args.materials.split(",") if m]
    for m in materials:
        if m not in SOURCES:
            parser.error(f"unknown material {m!r} (water, salt)")
    controllers = [c for c in args.controllers.split(",") if c]
    scales = [s for s in args.scales.split(",") if s]
    try:
        targets = [float(t) for t in args.targets.split(",") if t]
    except ValueError:
        parser.error("--targets: a comma-separated list of masses in g")
    wall = time.time()
    configs = [
        (material, controller, scale, target, args.seed + k)
        for material in materials
        for scale in scales
        for controller in controllers
        for target in targets
        for k in range(args.trials)
    ]
    jobs = [Job(str(i), pour_in_tempdir, (*config, args.trace, args.calibrated)) for i, config in enumerate(configs)]
    done = {}
    with Engine(workers=None if args.address else max(1, args.jobs), address=args.address, pythonpath=[ROOT]) as engine:
        for result in engine.run(jobs):
            material, controller, scale, target, seed = configs[int(result.key)]
            if not result.ok:
                print(
                    f"  {material} {controller} {scale} {target:g} g seed {seed}: FAILED {result.error}",
                    file=sys.stderr,
                    flush=True,
                )
                continue
            r = done[int(result.key)] = result.value
            print(
                f"  {material} {controller} {scale} {target:g} g seed {seed}: poured {r['poured_g']:.2f} g "
                f"({r['error_g']:+.2f}) in {r['time_s']:.1f} s",
                file=sys.stderr,
                flush=True,
            )
    results = [done[i] for i in sorted(done)]
    if args.trace:
        for r in results:
            print_phases(r)
    rows = summarise(results)
    print_table(rows, results)
    print(f"\n{len(results)} pours, seeds {args.seed}..{args.seed + args.trials - 1}, wall {time.time() - wall:.0f} s")
    figure = args.plot or (args.json.with_suffix(".png") if args.json else None)
    if figure and rows:
        plot(rows, figure)
        print(f"figure: {figure}")
    if args.json:
        args.json.write_text(json.dumps({"results": results}, indent=1) + "\n", encoding="utf-8")
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
