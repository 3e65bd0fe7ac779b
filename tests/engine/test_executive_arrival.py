"""Success means the job was done where it had to be, checked from the files a run writes.

Every check here reads the mission folder back (executive-model.yaml's standing areas,
executed.csv's rows, execution.json's events and margins) and measures with shapely; none asks
the executive's own objects whether it was inside. Also: controllable durations are the
executive's (a deadline the plan meets is met), the moves keep their text after a schedule
replan, and both CSV files give a row's acceleration one meaning (finite differences).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re

import numpy as np
import pytest
import shapely
import yaml

import office_case
from engine.execution.record import ExecutionStatus
from engine.mission import prepare_execution, write_execution_files
from engine.session import Session

WATER_ALL = office_case.mission()
# Rows are written with 4 decimals: a position may be rounded this far.
ROUNDING = 1e-4
ACTIVITY = re.compile(r"^\((\S+) (\S+) (.+)\)$")


@pytest.fixture(scope="module")
def office(coarse_office_file, tmp_path_factory):
    session = Session(coarse_office_file)
    run = session.mission(WATER_ALL, out=tmp_path_factory.mktemp("arrival"))
    assert run.feasible
    return session


def _rows(path) -> np.ndarray:
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return np.array([[float(r[k]) for k in ("t", "x", "y", "vx", "vy", "ax", "ay")]
                     for r in rows])


def _standing(folder) -> dict[str, shapely.Geometry]:
    """Each target's standing area, as executive-model.yaml writes it."""
    model = yaml.safe_load((folder / "executive-model.yaml").read_text())
    return {r["name"]: shapely.union_all([shapely.Polygon(ring) for ring in r["standing"]])
            for r in model["interest_regions"]}


def _activities(document: dict) -> list[tuple[str, int, float, float | None]]:
    """Each activity of execution.json's events: its text, plan, start and end (None: never)."""
    spans: dict[tuple[str, int], list[float]] = {}
    for event in document["events"]:
        if event["activity"] is not None:
            spans.setdefault((event["activity"], event["plan"]), []).append(event["time"])
    return [(text, plan, times[0], times[1] if len(times) > 1 else None)
            for (text, plan), times in spans.items()]


def _margin(area, xy: np.ndarray) -> np.ndarray:
    points = shapely.points(xy)
    depth = shapely.distance(area.boundary, points)
    return np.where(shapely.covers(area.buffer(ROUNDING), points), depth, -depth)


def _check_done_where_it_had_to_be(folder) -> dict:
    """Every activity at a target that ended had the vehicle inside the target's standing area
    from its start to its end; every move into one ended inside it; execution.json's margins
    agree. Returns execution.json."""
    document = json.loads((folder / "execution.json").read_text())
    rows = _rows(folder / "executed.csv")
    standing = _standing(folder)
    reported = {(m["activity"], m["plan"]): m for m in document["margins"]}
    checked = 0
    for text, plan, start, end in _activities(document):
        action, _, target = ACTIVITY.match(text).groups()
        if action == "move" or target not in standing:
            continue
        if end is None:
            # Under way when the execution ended: it must not be counted as done.
            assert document["status"] == "failed", text
            continue
        during = rows[(rows[:, 0] >= start - 1e-3) & (rows[:, 0] <= end + 1e-3)]
        assert len(during), text
        margins = _margin(standing[target], during[:, 1:3])
        assert margins.min() >= -ROUNDING, (text, margins.min())
        assert (text, plan) in reported, text
        assert reported[(text, plan)]["target"] == target
        assert reported[(text, plan)]["margin"] == pytest.approx(margins.min(), abs=1e-3)
        checked += 1
    for m in document["margins"]:
        if m["activity"].startswith("(move") and m["end"] is not None:
            row = rows[np.argmin(np.abs(rows[:, 0] - m["end"]))]
            margin = _margin(standing[m["target"]], row[None, 1:3])[0]
            assert margin >= -ROUNDING, m
            assert m["margin"] == pytest.approx(margin, abs=1e-3)
    if document["status"] == "succeeded":
        assert checked == len(standing), (checked, sorted(standing))
    return document


@pytest.mark.parametrize("disturbances, seed", [
    ((), 0), ((), 3), (("noise:0.2",), 0), (("noise:0.2",), 3), (("noise:0.2",), 5),
    (("slow:0.05",), 0),
], ids=["nominal-0", "nominal-3", "noise-0", "noise-3", "noise-5", "slow-0"])
def test_every_activity_reported_done_was_done_inside_its_targets_standing_area(
        office, disturbances, seed):
    office.execute(seed, disturbances)
    execution = office.run_execution()
    folder = office.last_run.files["execution.json"].parent
    document = _check_done_where_it_had_to_be(folder)
    if not disturbances:
        assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
        # The legs end well inside: nominal runs keep a margin, not a stop on the edge.
        assert min(m["margin"] for m in document["margins"]) >= 0.1
    if execution.status is ExecutionStatus.FAILED:
        assert re.search(r"left the standing area of \S+ by \d+\.\d{3} m", execution.reason) \
            or "overran" in execution.reason or "planner" in execution.reason, execution.reason


def test_drift_out_of_the_standing_area_during_an_activity_is_reported_not_succeeded(office):
    """Without the hold on its spot, noise carries the robot out while it waters (as every run
    did before): the execution fails naming the activity, the target and how far out it went,
    and executed.csv shows the robot that far out then."""
    office.execute(1, ("noise:0.2",))
    setup, run = office.last_setup, office.last_run
    executive = prepare_execution(setup, run)
    executive.settings = dataclasses.replace(executive.settings, hold_stiffness=0.0,
                                             hold_damping=0.0)
    execution = executive.run()
    folder = write_execution_files(setup, run, execution).files["execution.json"].parent
    assert execution.status is ExecutionStatus.FAILED
    found = re.match(r"^\((\w+) \S+ (\S+)\): the \S+ left the standing area of (\S+) by "
                     r"(\d+\.\d{3}) m at (\d+\.\d\d) s", execution.reason)
    assert found, execution.reason
    action, target, named, out, at = found.groups()
    assert action == "water" and named == target
    rows = _rows(folder / "executed.csv")
    row = rows[np.argmin(np.abs(rows[:, 0] - float(at)))]
    assert -_margin(_standing(folder)[target], row[None, 1:3])[0] == pytest.approx(
        float(out), abs=0.01)
    document = _check_done_where_it_had_to_be(folder)
    assert document["status"] == "failed"
    assert document["margins"][-1]["end"] is None and document["margins"][-1]["margin"] < 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_deadline_the_plans_schedule_meets_is_met_in_execution(coarse_office_file,
                                                                 tmp_path, seed):
    """The trajectory stage's schedule ends by the deadline (64 s of the 66 allowed); with the
    water durations the executive's to choose, the execution ends by it too, whatever the seed
    (drawn at random, they overran it)."""
    session = Session(coarse_office_file)
    upper = 66
    run = session.mission(office_case.mission(upper=upper), out=tmp_path)
    assert run.feasible
    session.execute(seed)
    planned = session.last_run.trajectory.trajectory
    assert planned.times[-1] <= upper
    execution = session.run_execution()
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    document = json.loads(session.last_run.files["execution.json"].read_text())
    assert max(e["time"] for e in document["events"]) <= upper + 1e-3


def test_both_csv_files_give_a_rows_acceleration_as_the_one_held_until_the_next_row(office):
    office.execute(0)
    office.run_execution()
    folder = office.last_run.files["execution.json"].parent
    for name in ("executed.csv", "trajectory.csv"):
        rows = _rows(folder / name)
        steps = np.diff(rows[:, 0])[:, None]
        change = np.diff(rows[:, 3:5], axis=0)
        # The velocity changes by the row's acceleration times the step to the next row (to
        # the files' 4 decimals); a row with no step after it has none.
        assert np.abs(rows[:-1, 5:7] * steps - change).max() <= 3e-4, name
        assert np.allclose(rows[:-1][steps[:, 0] <= 1e-9, 5:7], 0.0), name
        assert np.allclose(rows[-1, 5:7], 0.0), name
        assert np.abs(rows[:, 5:7]).max() > 0.1, name


def test_moves_keep_their_text_after_a_schedule_replan(office):
    """After schedule replans mid-move, execution.json names every activity of the new plans
    as the mission's plan (qsp.json) names it, never by a raw place id."""
    office.execute(seed=5)
    office.step()
    for _ in range(2):
        for _ in range(5):
            office._executive.tick()
        office._executive.replan("asked for by the test", schedule=True)
    execution = office.run_execution()
    assert execution.status is ExecutionStatus.SUCCEEDED, execution.reason
    folder = office.last_run.files["execution.json"].parent
    planned = {e["text"] for e in json.loads((folder / "qsp.json").read_text())["episodes"]}
    document = json.loads((folder / "execution.json").read_text())
    later = {e["activity"] for e in document["events"] if e["plan"] > 0 and e["activity"]}
    assert any(text.startswith("(move") for text in later)
    assert later <= planned, later - planned
