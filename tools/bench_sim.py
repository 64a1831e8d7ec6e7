#!/usr/bin/env python3
"""Benchmark the simulated lab: step rates, render time, and a whole scripted solubility run.

The scripted run drives SimBackend through its Backend interface only, as a stand-in for the
planner, executive and skills: pick the solid's beaker, pour about 10 g into the Petri dish
on the hotplate (pulsed tilts judged by the IKA's late scale), put it back; then, until the
solid has dissolved, pour about 10 g of water from the beaker on the balance, stir for a
minute, take two pictures. Where the vessels are and when it is dissolved come from the
truth (it stands in for perception and turbidity here). It reports simulated time against
wall-clock time: the issue asks for at least 20x faster than real time on this machine.

    python3 tools/bench_sim.py [--seed S] [--solute nacl|sucrose|alum] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from chembt.resources import tree_file  # noqa: E402
from chembt.sim import SimBackend  # noqa: E402
from chembt.sim.scripted import (  # noqa: E402
    CONTROL_PERIOD_S,
    approach_and_close,
    joint_move,
    moved,
    release_and_retreat,
    run_for,
    side_grasp_tcp,
    solve_ik,
)

LAB = tree_file("labs/paper_lab.yaml")


def stable_weight(device, backend, timeout_s: float = 8.0) -> float:
    """The next stable reading (IKA: read_weight; balance: read)."""
    read = device.read_weight if hasattr(device, "read_weight") else device.read
    end = backend.clock.now() + timeout_s
    reading = read()
    while not reading.stable and backend.clock.now() < end:
        run_for(backend, 0.1)
        reading = read()
    return reading.value


def pour_into_dish(
    backend, vessel_id: str, target_g: float, first_tilt: float, pour_angle: float, creep: float = 0.08
) -> float:
    """Carry ``vessel_id`` over the dish and pour about ``target_g`` by pulses; return the scale's figure."""
    lab = backend.lab
    vessel = lab.vessels[vessel_id]
    T_vessel = backend.truth.vessel_pose(vessel_id)
    grasp = side_grasp_tcp(T_vessel, vessel.radius_m, min(0.6 * vessel.height_m, vessel.height_m - 0.015))
    approach_and_close(backend, grasp)
    if not backend.gripper.holding():
        raise RuntimeError(f"could not grasp {vessel_id}")
    lift = moved(grasp, [0, 0, 0.15])
    joint_move(backend, solve_ik(backend, lift), 0.4)
    # stand the vessel so that its lip is over the dish's centre at the expected pour angle
    dish = backend.truth.vessel_pose("dish")[:3, 3]
    dish_height = lab.vessels["dish"].height_m
    over = moved(lift, [dish[0] - lift[0, 3], dish[1] - lift[1, 3], dish[2] + vessel.height_m + 0.06 - lift[2, 3]])
    lip_local = np.array([0.0, 0.0, vessel.height_m, 1.0])
    for _ in range(3):
        q = solve_ik(backend, over)
        q[-1] -= pour_angle
        T_vessel_tilted = backend.lab.robot.base @ backend.robot.fk(q, "tcp") @ backend.truth.T_tcp_vessel()
        axis = T_vessel_tilted[:3, 2]
        side = axis[:2] / max(np.linalg.norm(axis[:2]), 1e-9)
        lip_local[:2] = (vessel.radius_m - vessel.wall_m) * (T_vessel_tilted[:3, :3].T @ np.r_[side, 0.0])[:2]
        lip = (T_vessel_tilted @ lip_local)[:3]
        over = moved(over, [dish[0] - lip[0], dish[1] - lip[1], dish[2] + dish_height + 0.025 - lip[2]])
    joint_move(backend, solve_ik(backend, over), 0.4)
    hotplate = backend.devices["hotplate"]
    start = stable_weight(hotplate, backend)
    servo0 = backend.arm.joint_state().positions[-1]
    n = len(backend.arm.joint_names)

    low, high = backend.robot.lower[-1] + 0.02, backend.robot.upper[-1] - 0.02

    def servo_to(angle, rate):
        angle = min(max(angle, low), high)
        now = backend.arm.joint_state().positions[-1]
        v = np.zeros(n)
        v[-1] = -rate if angle < now else rate
        backend.arm.set_joint_velocities(v)
        for _ in range(int(abs(angle - now) / rate / CONTROL_PERIOD_S) + 2):
            if (backend.arm.joint_state().positions[-1] - angle) * np.sign(now - angle) <= 0:
                break
            backend.step(CONTROL_PERIOD_S)
        backend.arm.stop()

    # quickly to just short of where it should start, then creep until the (late) scale moves
    servo_to(servo0 - first_tilt, 0.6)
    poured = 0.0
    tilt = servo0 - first_tilt
    deepest = max(low, servo0 - pour_angle - 0.15)  # beyond this the stream would miss the dish
    for _ in range(60):
        if poured >= target_g - 1.0:
            break
        tilt = max(tilt - creep, deepest)
        servo_to(tilt, 0.3)
        run_for(backend, 0.6)
        servo_to(tilt + 0.25, 0.6)  # back off: stop the flow, wait for the scale to catch up
        run_for(backend, 3.6)
        before, poured = poured, hotplate.read_weight().value - start
        if poured - before >= 1.0:
            tilt += creep  # flowing: stay at this tilt for the next pulse
    servo_to(servo0, 0.8)
    poured = stable_weight(hotplate, backend) - start
    T_back = moved(grasp, [0, 0, 0.002])
    joint_move(backend, solve_ik(backend, lift), 0.4)
    joint_move(backend, solve_ik(backend, T_back), 0.3)
    release_and_retreat(backend)
    joint_move(backend, backend.robot.home, 0.6)
    return poured


def onset_tilt(vessel, volume_ml: float) -> float:
    """The tilt (rad) at which a nominal vessel holding ``volume_ml`` starts to pour (from the layout's geometry)."""
    from chembt.sim.geometry import surface_height

    r = vessel.radius_m - vessel.wall_m
    rim = vessel.height_m - vessel.wall_m
    lo, hi = 0.0, 1.55
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        t = math.tan(mid)
        if surface_height(volume_ml * 1e-6, t, r) + t * r < rim:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def scripted_solubility(seed: int, solute: str) -> dict:
    wall0 = time.perf_counter()
    backend = SimBackend(LAB, seed=seed)
    build_s = time.perf_counter() - wall0
    hotplate = backend.devices["hotplate"]
    images = 0
    solid = pour_into_dish(backend, f"{solute}_beaker", 10.0, first_tilt=1.35, pour_angle=1.6, creep=0.05)
    water = 0.0
    increments = 0
    while increments < 12:
        increments += 1
        beaker = backend.lab.vessels["water_beaker"]
        onset = onset_tilt(beaker, beaker.contents.liquids["water"] - water / 0.9982)
        water += pour_into_dish(backend, "water_beaker", 10.0, first_tilt=onset - 0.12, pour_angle=onset + 0.1)
        hotplate.set_stir_speed(400)
        hotplate.start_stirrer()
        run_for(backend, 60.0)
        hotplate.stop_stirrer()
        for _ in range(2):
            backend.camera.capture()
            images += 1
            run_for(backend, 2.0)
        if backend.truth.dissolved_fraction("dish") > 0.999:
            break
    wall = time.perf_counter() - wall0
    truth = backend.truth.contents("dish")
    result = {
        "seed": seed,
        "solute": solute,
        "increments": increments,
        "images": images,
        "solid_g_scale": solid,
        "water_g_scale": water,
        "solid_g_true": truth["solids_g"].get(solute, 0.0) + truth["dissolved_g"].get(solute, 0.0),
        "water_g_true": truth["liquids_ml"].get("water", 0.0) * 0.9982,
        "spilled_g": backend.truth.spilled_total_g(),
        "sim_time_s": backend.clock.now(),
        "wall_time_s": wall,
        "build_s": build_s,
        "step_wall_s": backend.timing["wall_time_s"],
    }
    result["speedup"] = result["sim_time_s"] / wall
    backend.close()
    return result


def micro(seed: int) -> dict:
    backend = SimBackend(LAB, seed=seed)
    out = {}
    t = time.perf_counter()
    run_for(backend, 20.0)
    out["idle_steps_per_s"] = 2000 / (time.perf_counter() - t)
    q0 = backend.arm.joint_state().positions
    goal = q0 + np.r_[0.4, -0.2, 0.2, 0.3, 0.0, 0.2, -0.3, 0.5][: len(q0)]
    t = time.perf_counter()
    steps0 = backend.timing["steps"]
    joint_move(backend, goal, 0.3)
    joint_move(backend, q0, 0.3)
    out["moving_steps_per_s"] = (backend.timing["steps"] - steps0) / (time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(5):
        backend.camera.capture()
    out["render_ms"] = 1000 * (time.perf_counter() - t) / 5
    backend.close()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solute", choices=("nacl", "sucrose", "alum"), default="nacl")
    parser.add_argument("--json", type=Path, help="write the figures as JSON here")
    args = parser.parse_args(argv)
    figures = {"micro": micro(args.seed), "solubility_run": scripted_solubility(args.seed, args.solute)}
    rows = [(k, v) for k, v in figures["micro"].items()] + [(k, v) for k, v in figures["solubility_run"].items()]
    width = max(len(k) for k, _ in rows)
    print(f"{'figure':<{width}}  value")
    for key, value in rows:
        text = f"{value:.3f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
