"""execution.json, executed.csv and trajectory.csv of a run a closed door forces to replan,
read back from the run folder.

A closed door makes the executive replan the trajectory and then the planner plan the rest
again from RMPL that writes each place as its 64-bit id: the record must still name every move
by its text (rooms' and objects' symbols), as qsp.json does. Both CSV files give a row's
acceleration the meaning docs/formats.md gives it, checked by finite differences.
"""

from __future__ import annotations

import csv
import json
import re

import numpy as np

from engine.execution.record import ReplanKind

# A place id written as a raw integer (they are 64-bit: 19 digits), anywhere in a text.
RAW_ID = re.compile(r"\b\d{12,}\b")


def _folder(session):
    return session.last_run.files["execution.json"].parent


def _rows(path) -> np.ndarray:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return np.array([[float(r[k]) for k in ("t", "x", "y", "vx", "vy", "ax", "ay")]
                     for r in rows])


def test_the_closed_door_forces_a_schedule_replan(blocked_office):
    kinds = [r.what for r in blocked_office.last_run.execution.replans]
    assert ReplanKind.TRAJECTORY in kinds and ReplanKind.PLAN in kinds


def test_every_move_after_the_replan_is_named_by_its_text(blocked_office):
    folder = _folder(blocked_office)
    document = json.loads((folder / "execution.json").read_text())
    planned = {e["text"] for e in json.loads((folder / "qsp.json").read_text())["episodes"]}
    later = [e["activity"] for e in document["events"] if e["plan"] > 0 and e["activity"]]
    moves = [text for text in later if text.startswith("(move ")]
    # Every move of the mission is planned again after the door (the first is under way).
    assert len(set(moves)) == 6
    assert set(later) <= planned, set(later) - planned
    assert all(re.fullmatch(r"\(move robot1 \(location plant-\d\)\)", m) for m in moves), moves
    for margin in document["margins"]:
        assert margin["activity"] in planned, margin
    # Nowhere in the record: not in the events, the margins, the replans' reasons or the state.
    events = json.dumps([document["events"], document["margins"], document["replans"]])
    assert RAW_ID.search(events) is None, RAW_ID.search(events)


def test_both_csv_files_of_the_run_give_acceleration_one_meaning(blocked_office):
    """docs/formats.md: a row's ax, ay are the acceleration held from its t to the next row's
    (0 on the last), so the next row's velocity is this row's plus it times the step, and its
    position the one that constant acceleration reaches."""
    folder = _folder(blocked_office)
    for name in ("trajectory.csv", "executed.csv"):
        rows = _rows(folder / name)
        steps = np.diff(rows[:, 0])
        assert (steps >= 0).all(), name
        change = np.diff(rows[:, 3:5], axis=0)
        held = rows[:-1, 5:7] * steps[:, None]
        moving = steps > 1e-9
        # To the files' 4 decimals, over every step with time in it.
        assert np.abs(held[moving] - change[moving]).max() <= 3e-4, name
        # And the position moves as a body under that constant acceleration: x + v dt + a dt²/2.
        dt = steps[:, None]
        reached = rows[:-1, 1:3] + rows[:-1, 3:5] * dt + rows[:-1, 5:7] * dt ** 2 / 2
        assert np.abs(reached - rows[1:, 1:3]).max() <= 5e-4, name
        assert np.allclose(rows[-1, 5:7], 0.0), name
        assert np.abs(rows[:, 5:7]).max() > 0.1, name
        # Not the other meaning: the step that ends at the row would not match as well.
        ending = rows[1:, 5:7] * steps[:, None]
        assert np.abs(ending[moving] - change[moving]).max() > 10 * 3e-4, name
