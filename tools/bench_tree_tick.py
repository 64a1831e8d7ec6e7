"""Per-tick cost of driving a tree: py_trees' BehaviourTree.tick, chembt's RunTree.tick, a bare root.tick() loop.

A 158-node tree shaped like a compiled experiment (12 memory sequences of 12 leaves, one
leaf running), ticked with the executive's StatusVisitor and a post-tick handler. Usage:
``python3 tools/bench_tree_tick.py``; prints microseconds per tick.
"""

import time

import py_trees
from py_trees.common import Status

from chembt.bt.executive import RunTree, StatusVisitor

TICKS = 20000


class Running(py_trees.behaviour.Behaviour):
    def update(self) -> Status:
        return Status.RUNNING


class Done(py_trees.behaviour.Behaviour):
    def update(self) -> Status:
        return Status.SUCCESS


class Notes:
    """What StatusVisitor calls on the executive: here it only counts."""

    def __init__(self) -> None:
        self.count = 0

    def _note(self, node) -> None:
        self.count += 1


def experiment_like() -> py_trees.behaviour.Behaviour:
    steps = []
    for i in range(12):
        leaves = [Done(f"s{i}_{j}") for j in range(12)] + ([Running("running")] if i == 9 else [])
        steps.append(py_trees.composites.Sequence(f"step {i}", memory=True, children=leaves))
    return py_trees.composites.Sequence("experiment", memory=True, children=steps)


def per_tick_us(tick) -> float:
    for _ in range(5):
        tick()
    start = time.perf_counter()
    for _ in range(TICKS):
        tick()
    return (time.perf_counter() - start) / TICKS * 1e6


def with_tree(cls) -> float:
    tree = cls(experiment_like())
    tree.visitors.append(StatusVisitor(Notes()))
    tree.add_post_tick_handler(lambda tree: None)
    return per_tick_us(tree.tick)


def bare() -> float:
    root, notes = experiment_like(), Notes()

    def tick() -> None:
        for node in root.tick():
            notes._note(node)

    return per_tick_us(tick)


if __name__ == "__main__":
    nodes = len(list(experiment_like().iterate()))
    for _ in range(3):
        print(
            f"{nodes} nodes: BehaviourTree.tick {with_tree(py_trees.trees.BehaviourTree):.1f} us, "
            f"RunTree.tick {with_tree(RunTree):.1f} us, bare root.tick loop {bare():.1f} us"
        )
