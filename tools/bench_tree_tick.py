"""Per-tick cost of driving a tree: py_trees' BehaviourTree.tick, chembt's RunTree.tick, a bare root.tick() loop.

A 158-node tree shaped like a compiled experiment (12 memory sequences of 12 leaves, one
leaf running), ticked with the executive's StatusVisitor and a post-tick handler. Usage:
``python3 tools/bench_tree_tick.py``; prints microseconds per tick.
"""
import time
import py_trees
from py_trees.common import Status
from chembt.bt.executive import RunTree, StatusVisitor

class R(py_trees.behaviour.Behaviour):
    def update(self): return Status.RUNNING
class S(py_trees.behaviour.Behaviour):
    def update(self): return Status.SUCCESS

def make():
    goals = [py_trees.composites.Sequence(f"g{i}", True, [S(f"s{i}_{j}") for j in range(12)] + ([R("r")] if i == 9 else [])) for i in range(12)]
    return py_trees.composites.Sequence("root", True, goals)

class Exec:  # what StatusVisitor calls
    n = 0
    def _note(self, node): self.n += 1
N = 20000
def bench(tree_cls):
    root = make()
    ex = Exec()
    tree = tree_cls(root); tree.visitors.append(StatusVisitor(ex)); tree.add_post_tick_handler(lambda t: None)
    for _ in range(5): tree.tick()
    t = time.perf_counter()
    for _ in range(N): tree.tick()
    return (time.perf_counter() - t) / N * 1e6, len(list(root.iterate()))
def bare():
    root = make(); ex = Exec()
    for _ in range(5):
        for n in root.tick(): ex._note(n)
    t = time.perf_counter()
    for _ in range(N):
        for n in root.tick(): ex._note(n)
    return (time.perf_counter() - t) / N * 1e6
for _ in range(3):
    a, nodes = bench(py_trees.trees.BehaviourTree); b, _ = bench(RunTree); c = bare()
    print(f"{nodes} nodes: BehaviourTree.tick {a:.1f} us, RunTree.tick {b:.1f} us, bare root.tick loop {c:.1f} us")
