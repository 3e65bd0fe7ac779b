"""Runs shared by the engine's tests that read one mission's outputs from several sides."""

from __future__ import annotations

import pytest

import office_case
from engine.session import Session

CLOSED_DOOR = "block:lobby/hallway-south"


@pytest.fixture(scope="session")
def blocked_office(coarse_office_file, tmp_path_factory) -> Session:
    """The office's plant-watering mission executed with the door from the lobby to the south
    hallway closed: a trajectory replan round the other way, then a schedule replan (the
    planner plans what is left). The Session holds the run (``last_run``, ``last_setup``)."""
    session = Session(coarse_office_file)
    run = session.mission(office_case.mission(), out=tmp_path_factory.mktemp("blocked"))
    assert run.feasible
    session.execute(0, (CLOSED_DOOR,))
    execution = session.run_execution()
    assert execution.succeeded, execution.reason
    return session
