"""The states of a run, their named sets, and the one transition check."""

from __future__ import annotations

from enum import StrEnum


class RunState(StrEnum):
    """Where a run is in its life.

    queued: waiting for the rig; running: the scan loop owns the rig; finished,
    aborted, failed: how the scan loop ended; interrupted: the server stopped
    (crash or shutdown) before the run ended, its partial files kept.
    """

    QUEUED = "queued"
    RUNNING = "running"
    FINISHED = "finished"
    ABORTED = "aborted"
    FAILED = "failed"
    INTERRUPTED = "interrupted"


ACTIVE: frozenset[RunState] = frozenset({RunState.QUEUED, RunState.RUNNING})
"""States of a run that still wants the rig: it may be aborted, not deleted."""

FINAL: frozenset[RunState] = frozenset(set(RunState) - ACTIVE)
"""States a run never leaves: it may be deleted, not aborted."""

TRANSITIONS: dict[RunState, frozenset[RunState]] = {
    RunState.QUEUED: frozenset({RunState.RUNNING, RunState.ABORTED, RunState.INTERRUPTED}),
    RunState.RUNNING: frozenset(
        {RunState.FINISHED, RunState.ABORTED, RunState.FAILED, RunState.INTERRUPTED}
    ),
    **{state: frozenset() for state in FINAL},
}


class TransitionError(Exception):
    """A run's state forbids the change asked for (the API answers 409)."""


def check_transition(run_id: str, current: RunState, new: RunState) -> None:
    """Raise :class:`TransitionError` unless a run may go from ``current`` to ``new``."""
    if new not in TRANSITIONS[current]:
        raise TransitionError(f"scan {run_id} is {current.value}: it cannot become {new.value}")
