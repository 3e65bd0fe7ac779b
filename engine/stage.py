"""How far a mission goes (Stage): the pipeline's stages, in order.

Light on purpose: the Session and the faces name the stages at import time without loading
the pipeline (engine.mission), so this module imports nothing and holds no logic.
"""

from __future__ import annotations

import enum


class Stage(enum.Enum):
    """How far a mission goes: to the plan, the executive's model, its safe regions, the
    trajectory through them, or through execution."""

    PLAN = "plan"
    MODEL = "model"
    REGIONS = "regions"
    TRAJECTORY = "trajectory"
    EXECUTION = "execution"
