"""Why an active-recognition episode ended: the closed set of stop reasons (strings in JSON)."""

from __future__ import annotations

from enum import StrEnum


class StopReason(StrEnum):
    """The stop rules of an episode, and why replay or planning ended one."""

    SINGLE_HYPOTHESIS = "single_hypothesis"  # one hypothesis class is left
    CONFIDENCE_MARGIN = "confidence_margin"  # the best class leads the next by the margin
    MAX_VIEWS = "max_views"  # the view budget is spent
    NO_REACHABLE_VIEW = "no_reachable_view"  # the planner has no reachable, unvisited view
    INDISTINGUISHABLE = "indistinguishable"  # no reachable view separates the classes left
    NO_OBJECT = "no_object"  # no view showed an object
    END_OF_BAG = "end_of_bag"  # bag replay ran out of views before a stop rule fired


# The stop reasons that settle the answer (the engine may still confirm it from a second view).
SETTLING = frozenset({StopReason.SINGLE_HYPOTHESIS, StopReason.CONFIDENCE_MARGIN, StopReason.INDISTINGUISHABLE})
