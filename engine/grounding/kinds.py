"""The order of a mission's tour (TourOrder), as the operator chooses it.

Light on purpose: the Session names it to the faces at import time without loading algorithm
2, so this module imports nothing of the engine and holds no logic.
"""

from __future__ import annotations

import enum


class TourOrder(enum.Enum):
    """The order of the calls in ``main``."""

    SHORTEST = "shortest"
    AS_FOUND = "as-found"
