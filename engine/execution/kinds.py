"""Where an execution stands (ExecutionStatus): the executive's word the faces read.

Light on purpose: the Session names it to the faces at import time without loading the
executive, so this module imports nothing of the engine and holds no logic.
"""

from __future__ import annotations

import enum


class ExecutionStatus(enum.Enum):
    """Where an execution stands."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
