"""The planner's small enums, the words its results carry: how a run ended (PlanStatus), the
controllability asked for (Control), where a constraint comes from (ConstraintKind).

Light on purpose: the Session names them to the faces at import time without loading the
planner, so this module imports nothing of the engine and holds no logic.
"""

from __future__ import annotations

import enum


class PlanStatus(enum.Enum):
    """How a planning run ended: ``INFEASIBLE`` is proven; ``GAVE_UP`` hit the search budget."""

    OK = "ok"
    INFEASIBLE = "infeasible"
    GAVE_UP = "gave-up"


class Control(enum.Enum):
    """What a plan with contingent durations must be: merely consistent (some outcome works),
    strongly controllable (one schedule fits every outcome) or dynamically controllable (a
    schedule can be chosen as the outcomes are observed)."""

    CONSISTENT = "consistent"
    STRONG = "strong"
    DYNAMIC = "dynamic"


class ConstraintKind(enum.Enum):
    """Where a temporal constraint comes from; the value is what JSON prints."""

    EPISODE = "episode"
    PROGRAM = "program"
    SEQUENCE = "sequence"
    PARALLEL = "parallel"
    CHOICE = "choice"
    DELAY = "delay"
    CAUSAL_LINK = "causal-link"
    THREAT = "threat"
