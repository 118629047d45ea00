"""OMRM's latency bounds and what one query has spent of them.

A query with no answer must leave the caller's fallback planner its time, so the search ends
after ``max_transitions`` collision-free candidates whose transition collides, once the
transition walks have spent ``transition_budget`` samples (layer (a) samples, an FCL-decided
sample counting ``planner.collision.FCL_SAMPLE_COST``), or once ``screen_budget`` ranked
candidates have been screened (see :class:`planner.omrm.OMRMOptions`). ``hard_budget_ms`` is
the wall-time bound of a complete search (:meth:`planner.omrm.OMRMOptions.complete`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .options import OMRMOptions


class BudgetSpent(Exception):
    """A latency bound ended the search; the message is the result's ``reason``."""


@dataclass
class SearchBudget:
    """The latency bounds of one query and what it has spent (per-query scratch, mutable).

    Invariant: ``skipped`` and ``spent`` only grow during a query.

    Attributes:
        max_transitions: collision-free candidates whose transition collides before the
            search ends (None: no limit).
        transition_samples: walk samples the transition checks may spend (0: no limit).
        screen_candidates: ranked candidates the screen may look at (None: all of them).
        skipped: collision-free candidates skipped so far because their transition collides.
        spent: transition walk samples spent so far.
        hard_ms: the wall-time bound [ms] (None: none); deadline: its end (``time.perf_counter``).
    """

    max_transitions: int | None
    transition_samples: int
    screen_candidates: int | None
    skipped: int = 0
    spent: int = 0
    hard_ms: float | None = None
    deadline: float = float("inf")

    @classmethod
    def from_options(cls, options: OMRMOptions, t0: float | None = None) -> SearchBudget:
        """The bounds of ``options``, nothing spent; the wall-time bound counts from ``t0`` (default: now)."""
        ms = options.hard_budget_ms
        start = time.perf_counter() if t0 is None else t0
        deadline = float("inf") if ms is None else start + float(ms) / 1e3
        return cls(
            options.max_transitions, options.transition_budget or 0, options.screen_budget, 0, 0, ms, deadline
        )

    def check_time(self) -> None:
        """Raise :class:`BudgetSpent` once the hard wall-time bound is used up."""
        if time.perf_counter() >= self.deadline:
            raise BudgetSpent(
                f"the hard budget ({self.hard_ms:g} ms) ran out before every collision-free candidate's "
                "transition was checked; use the fallback planner"
            )

    def walk_allowance(self) -> int:
        """Samples the next transition walk may spend: >= 1, or 0 for no limit."""
        return max(self.transition_samples - self.spent, 1) if self.transition_samples else 0

    def check_transitions(self) -> None:
        """Raise :class:`BudgetSpent` when ``max_transitions`` or the sample budget is used up."""
        if self.max_transitions is not None and self.skipped >= self.max_transitions:
            raise BudgetSpent(
                f"no alternative configuration with a free direct transition among the first "
                f"{self.skipped} collision-free candidates (max_transitions); use the fallback planner"
            )
        if self.transition_samples and self.spent >= self.transition_samples:
            raise self.samples_spent()

    def samples_spent(self) -> BudgetSpent:
        """The exception that ends the search when a walk ran out of samples."""
        return BudgetSpent(
            f"the transition budget ({self.transition_samples} walk samples) is spent without a "
            "free transition; use the fallback planner"
        )

    def screen_stop(self, checked: int, candidates: int) -> str | None:
        """Why the screen stopped before the end of the ranking, or None when it was not the bound.

        Args:
            checked: ranked candidates screened.
            candidates: C, all candidates of the query.
        """
        limit = self.screen_candidates
        if limit is not None and checked >= limit and checked < candidates:
            return (
                f"no alternative configuration among the first {checked} ranked candidates of "
                f"{candidates} (screen_budget); use the fallback planner"
            )
        return None
