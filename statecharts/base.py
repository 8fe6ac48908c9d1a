"""The common frame of the charts: a `transitions` machine built from declared data.

States and transitions are class-level data (STATES, TRANSITIONS), the machine processes events
queued, an exception in a callback goes to one hook (logged, turned into a ChartError command
for the runner), every state change is logged with job, level, task and agent, and a trigger
the chart does not take in its state (no transition from it, or every guard false) is counted
per trigger and logged: never silently dropped.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, ClassVar

import structlog
from transitions.extensions import HierarchicalMachine

from cellctl.core.levels import level_number


class ChartError(Exception):
    """A callback of a chart raised; the runner puts the cell in fault."""


class Chart:
    """Base of the human, robot and cell charts: outbox, clock value, logging context."""

    NAME: ClassVar[str] = "chart"
    STATES: ClassVar[list[Any]] = []
    TRANSITIONS: ClassVar[list[dict[str, Any]]] = []
    INITIAL: ClassVar[str] = "off"
    QUIET: ClassVar[frozenset[str]] = frozenset({"scan", "press"})  # internal, every scan

    state: str

    def __init__(self) -> None:
        self.outbox: list[Any] = []
        self.errors: list[str] = []
        self.now = 0.0
        self.job: str | None = None
        self.level: int | None = None
        self.task: str | None = None
        self.agent: str | None = None
        self._log = structlog.get_logger(f"statecharts.{self.NAME}")
        self._before: dict[str, Any] = {}  # the context before the running transition
        self.ignored: Counter[str] = Counter()  # trigger -> times the chart did not take it
        self.machine = HierarchicalMachine(
            model=self, states=self.STATES, transitions=self.TRANSITIONS,
            initial=self.INITIAL, queued=True, send_event=True, auto_transitions=False,
            ignore_invalid_triggers=True, on_exception=self._on_exception,
            before_state_change=self._snapshot, after_state_change=self._log_transition,
            finalize_event=self._count_ignored, name=self.NAME,
        )

    def emit(self, command: Any) -> None:
        self.outbox.append(command)

    def drain(self) -> list[Any]:
        out, self.outbox = self.outbox, []
        return out

    def context(self) -> dict[str, Any]:
        """The logging context: the level as people read it (from 1, cellctl.core.levels)."""
        return {"job": self.job, "level": level_number(self.level), "task": self.task,
                "agent": self.agent}

    def _snapshot(self, event: Any) -> None:
        self._before = self.context()

    def _log_transition(self, event: Any) -> None:
        """Logged with what the transition was about: a task ended names the task it ended."""
        name = event.event.name
        if name in self.QUIET and event.transition.dest is None:
            return
        ctx = {k: v if v is not None else self._before.get(k)
               for k, v in self.context().items()}
        self._log.info("transition", chart=self.NAME, trigger=name,
                       source=event.transition.source, dest=event.transition.dest or "(internal)",
                       state=self.state, t=round(self.now, 3), **ctx)

    def _count_ignored(self, event: Any) -> None:
        """A trigger that moved nothing: counted and logged with the chart's context (the
        machine's `ignore_invalid_triggers` would otherwise drop it without a word)."""
        if event.result or event.error is not None or event.event is None:
            return
        name = event.event.name
        self.ignored[name] += 1
        why = "no transition from this state" if event.transition is None else "guards false"
        self._log.info("trigger ignored", chart=self.NAME, trigger=name, state=self.state,
                       why=why, count=self.ignored[name], t=round(self.now, 3),
                       **self.context())

    def _on_exception(self, event: Any) -> None:
        err = event.error
        self._log.error("chart callback failed", chart=self.NAME, trigger=event.event.name,
                        state=self.state, error=repr(err), **self.context())
        self.errors.append(f"{self.NAME} chart, {event.event.name}: {err!r}")
        self.emit(ChartError(self.errors[-1]))
