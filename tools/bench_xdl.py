"""How fast chembt reads and checks XDL: parse, validate, and validate against a lab, by file size.

    python3 tools/bench_xdl.py [--steps 100 1000 5000] [--repeat 5] [--json OUT]

Each row is a synthetic file (chembt.xdl.synthetic.long_experiment: additions, stirring,
heating, transfers, washes, Repeat/Monitor, parameters) of N top-level steps; the times
are the median of ``--repeat`` runs: ``parse`` (text to typed steps), ``validate`` (parse,
then every step's normalised line, as ``chembt validate`` prints it) and ``with lab``
(also what the paper bench can execute of each step, and the binding to its layout, as
``chembt validate --lab``: such a long file overfills the dish, and every one of those
problems is found and listed). Prints a table; ``--json`` writes the rows.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from chembt.errors import InputError
from chembt.resources import DEFAULT_LAB, tree_file
from chembt.world.binding import bind
from chembt.world.capability import executability
from chembt.world.layout import load_lab
from chembt.xdl import parse_string
from chembt.xdl.synthetic import long_experiment


def _median_s(work, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure(steps: int, repeat: int, lab) -> dict:
    text = long_experiment(steps)

    def parse():
        return parse_string(text, source=f"long{steps}.xdl")

    def validate():
        return [step.describe() for step in parse().walk()]

    def with_lab():
        """Its verdicts, and the lab's problems (a long file overfills the dish: every one is found and listed)."""
        experiment = parse()
        verdicts = executability(experiment, lab)
        try:
            binding = bind(experiment, lab, skip=[v.step for v in verdicts if not v.executable])
        except InputError as exc:
            return [str(d) for d in exc.diagnostics]
        return [(step.describe(), binding.find(step)) for step in experiment.walk()]

    experiment = parse()
    return {
        "steps": steps,
        "nested_steps": sum(1 for _ in experiment.walk()),
        "kib": round(len(text.encode()) / 1024, 1),
        "parse_s": round(_median_s(parse, repeat), 4),
        "validate_s": round(_median_s(validate, repeat), 4),
        "with_lab_s": round(_median_s(with_lab, repeat), 4),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[100, 1000, 5000], help="file sizes in top-level steps")
    parser.add_argument("--repeat", type=int, default=5, help="runs per measurement (the median is reported)")
    parser.add_argument("--json", metavar="OUT", help="write the rows as JSON")
    args = parser.parse_args(argv)
    lab = load_lab(tree_file(DEFAULT_LAB))
    rows = [measure(n, args.repeat, lab) for n in args.steps]
    print(f"{'steps':>6} {'nested':>7} {'KiB':>7} {'parse s':>9} {'validate s':>11} {'with lab s':>11}")
    for row in rows:
        print(
            f"{row['steps']:>6} {row['nested_steps']:>7} {row['kib']:>7} {row['parse_s']:>9.4f} {row['validate_s']:>11.4f} "
            f"{row['with_lab_s']:>11.4f}"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(
                {
                    "machine": platform.platform(),
                    "python": platform.python_version(),
                    "repeat": args.repeat,
                    "rows": rows,
                },
                out,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
