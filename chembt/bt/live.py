"""What a person watching a run sees: a live tree in a terminal, plain lines elsewhere.

:class:`LiveView` (``--live`` on a terminal) redraws the tree in place with rich: each
node's status and feedback message, progress bars for pours, stirring, waits and heating,
the goal being worked on expanded and the others folded to one line. It redraws at most
``refresh_hz`` times a wall-clock second, however fast the simulation ticks.
:class:`PlainProgress` (no terminal, or no ``--live``) prints a line when a step starts
or ends, when a skill finishes or fails, and at each quarter of a long skill's progress,
so a log file tells the same story.
"""

from __future__ import annotations

import sys
import time

from py_trees.common import Status
from py_trees.decorators import Decorator
from rich.console import Console
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text
from rich.tree import Tree

from chembt.bt.skill import Skill

MARKS = {Status.SUCCESS: "✓", Status.FAILURE: "✗", Status.RUNNING: "▶", Status.INVALID: "·"}
STYLES = {Status.SUCCESS: "green", Status.FAILURE: "bold red", Status.RUNNING: "bold yellow", Status.INVALID: "dim"}


def make_view(root, live: bool = False, stream=None):
    """The rich view when asked for and on a terminal, plain lines otherwise."""
    stream = stream if stream is not None else sys.stdout
    if live and getattr(stream, "isatty", lambda: False)():
        return LiveView(root, stream)
    return PlainProgress(root, stream)


def _fmt_progress(progress) -> str:
    done, total, unit = progress
    return f"{done:.1f}/{total:.1f} {unit}"


class PlainProgress:
    """Plain progress lines, one event a line, with the run clock's time."""

    long_s = 10.0  # timed skills shorter than this get no progress lines

    def __init__(self, root, stream=None):
        self.root = root
        self.stream = stream if stream is not None else sys.stdout
        self._announced: set = set()
        self._quarters: dict = {}

    @property
    def goals(self) -> set:
        """The steps: the root's children, asked each time (chembt run adds an experiment's steps once it planned)."""
        return {id(g) for g in getattr(self.root, "children", [])}

    def _line(self, t: float, text: str) -> None:
        print(f"[{t:9.1f} s] {text}", file=self.stream, flush=True)

    def _goal_of(self, node):
        while node is not None and id(node) not in self.goals:
            node = node.parent
        return node

    def _announce(self, node, t: float) -> None:
        goal = self._goal_of(node)
        if goal is not None and id(goal) not in self._announced:
            self._announced.add(id(goal))
            self._line(t, goal.name)

    def on_status(self, node, t: float) -> None:
        status = node.status
        if id(node) in self.goals:
            self._announce(node, t)
            if status == Status.FAILURE:
                self._line(t, f"{node.name}: FAILED")
            return
        if status == Status.INVALID:
            return
        self._announce(node, t)
        if isinstance(node, Skill) and status in (Status.SUCCESS, Status.FAILURE):
            message = f" — {node.feedback_message}" if node.feedback_message else ""
            word = "done" if status == Status.SUCCESS else "FAILED"
            if status == Status.FAILURE and type(node.parent).__name__ == "FailureIsSuccess":
                word = "observed (condition not met yet)"
            loop = getattr(node.parent, "parent", None)
            if getattr(loop, "until", None) is node:
                word = "condition met" if status == Status.SUCCESS else "condition not met yet"
                word += f" (round {loop.iteration} of at most {loop.max_iterations})"
            self._line(t, f"  {node.name}: {word}{message}")
        elif (
            not isinstance(node, Skill)
            and status == Status.RUNNING
            and node.feedback_message
            and type(node).__name__ in ("Retry", "RepeatUntil")
        ):
            self._line(t, f"  {node.name}: {node.feedback_message}")

    def update(self, executive) -> None:
        """A line at each quarter of a long skill (a wait, a stir, a heat-up, a pour)."""
        for skill in executive.running_skills():
            progress = skill.progress
            if progress is None or progress[1] <= 0 or (progress[2] == "s" and progress[1] < self.long_s):
                continue
            done, total, _ = progress
            quarter = int(4 * max(0.0, min(1.0, done / total)))
            key = (skill.id, skill.runs)
            if 0 < quarter < 4 and quarter > self._quarters.get(key, 0):
                self._quarters[key] = quarter
                self._line(executive.clock.now(), f"  {skill.name}: {_fmt_progress(progress)}")

    def close(self, outcome) -> None:
        self._line(
            outcome.sim_time_s,
            f"{outcome.outcome}: {outcome.reason} (sim {outcome.sim_time_s:.1f} s, wall {outcome.wall_time_s:.1f} s)",
        )


class LiveView:
    """The tree redrawn in place (rich.live), drawn once and folded to fit the terminal.

    The running step is drawn in full (each node once: a decorator's child is its only
    child, not also its ``decorated``); each finished step is one line with its outcome and
    how long it took on the run's clock; each step to come is one line. Every label is cut
    to the console's width with an ellipsis, progress bars included.
    """

    refresh_hz = 8.0
    indent = 4  # rich.tree's guide width per level
    bar_width = 20

    def __init__(self, root, stream=None, console=None):

        self.root = root
        self.console = console or Console(file=stream if stream is not None else sys.stdout)
        self.live = Live(console=self.console, auto_refresh=False, transient=False)
        self._last = 0.0
        self.sim_time = 0.0
        self.started: dict = {}  # node id -> run-clock time it last started running
        self.ended: dict = {}  # node id -> run-clock time it last finished
        self._seen: dict = {}
        self.live.start()

    def _track(self, node, t: float) -> None:
        """Note when ``node`` started and finished (from status changes, on the run's clock)."""
        status = node.status
        if self._seen.get(node.id) == status:
            return
        self._seen[node.id] = status
        if status == Status.RUNNING:
            self.started[node.id] = t
            self.ended.pop(node.id, None)
        elif status in (Status.SUCCESS, Status.FAILURE):
            self.started.setdefault(node.id, t)
            self.ended[node.id] = t

    def on_status(self, node, t: float) -> None:
        self._track(node, t)

    def update(self, executive) -> None:
        self.sim_time = executive.clock.now()
        for node in [self.root, *getattr(self.root, "children", [])]:  # steps are timed even without on_status
            self._track(node, self.sim_time)
        now = time.monotonic()
        if now - self._last < 1.0 / self.refresh_hz:
            return
        self._last = now
        self.live.update(self.render(), refresh=True)

    def render(self):

        width = self.console.width
        tree = Tree(self._label(self.root, 0, width, suffix=f"  t = {self.sim_time:.1f} s"))
        for goal in getattr(self.root, "children", []):
            if goal.status == Status.RUNNING:
                self._add_branch(tree, goal, 1, width)
            else:
                tree.add(self._label(goal, 1, width, suffix=self._outcome(goal)))
        return tree

    def _add_branch(self, parent, node, depth: int, width: int) -> None:
        """``node`` and, while it runs, everything under it, each node once; a finished node or one
        to come is one line (its decorators folded into the node they decorate)."""
        if node.status != Status.RUNNING:
            parent.add(self._label(node, depth, width, suffix=self._outcome(node), shown=_decorated_leaf(node)))
            return
        branch = parent.add(self._label(node, depth, width))
        for child in node.children:
            self._add_branch(branch, child, depth + 1, width)

    def _outcome(self, node) -> str:
        """A finished step's outcome and time ("done in 12.3 s"); nothing for one to come."""
        if node.status not in (Status.SUCCESS, Status.FAILURE):
            return ""
        word = "done" if node.status == Status.SUCCESS else "FAILED"
        start, end = self.started.get(node.id), self.ended.get(node.id)
        took = f" in {end - start:.1f} s" if start is not None and end is not None else ""
        return f"  {word}{took}"

    def _label(self, node, depth: int, width: int, suffix: str = "", shown=None):

        status = node.status
        room = max(8, width - self.indent * depth - 1)
        progress = getattr(node, "progress", None)
        bar = status == Status.RUNNING and progress and progress[1] > 0
        amount = _fmt_progress(progress) if bar else ""
        if bar and room - self.bar_width - len(amount) - 2 >= 12:
            room -= self.bar_width + len(amount) + 2
        else:  # too narrow for a bar: the numbers only
            bar = False
        shown = shown if shown is not None else node  # the name and message drawn (a folded decorator's child's)
        text = Text(f"{MARKS[status]} {shown.name}", style=STYLES[status])
        if amount and not bar:  # the numbers before the message: the message is what gets cut
            text.append(f"  {amount}", style="cyan")
        text.append(
            suffix, style="dim" if status == Status.RUNNING else STYLES[status]
        )  # before the message, which gets cut
        message = shown.feedback_message or node.feedback_message
        if message and status != Status.INVALID:
            text.append(f"  {message}", style="italic")
        text.truncate(room, overflow="ellipsis")
        if not bar:
            return text
        grid = Table.grid(padding=(0, 1))
        grid.add_column(width=room, no_wrap=True)
        grid.add_row(
            text,
            ProgressBar(total=float(progress[1]), completed=float(min(progress[0], progress[1])), width=self.bar_width),
            Text(amount, style="cyan"),
        )
        return grid

    def close(self, outcome) -> None:
        self.sim_time = outcome.sim_time_s
        for node in [self.root, *getattr(self.root, "children", [])]:
            self._track(node, self.sim_time)
        self.live.update(self.render(), refresh=True)
        self.live.stop()
        style = "green" if outcome.outcome == "done" else "bold red"
        self.console.print(
            f"[{style}]{outcome.outcome}[/{style}]: {outcome.reason} "
            f"(sim {outcome.sim_time_s:.1f} s, wall {outcome.wall_time_s:.1f} s)"
        )


def _decorated_leaf(node):
    """The node a chain of decorators wraps (``node`` itself when it is no decorator)."""
    while isinstance(node, Decorator):
        node = node.decorated
    return node


class ViewGroup:
    """Several views as one (the terminal view, the record's 3-D state sampler, a browser view)."""

    def __init__(self, *views):
        self.views = [v for v in views if v is not None]

    def on_status(self, node, t: float) -> None:
        for view in self.views:
            if hasattr(view, "on_status"):
                view.on_status(node, t)

    def update(self, executive) -> None:
        for view in self.views:
            view.update(executive)

    def close(self, outcome) -> None:
        for view in self.views:
            view.close(outcome)
