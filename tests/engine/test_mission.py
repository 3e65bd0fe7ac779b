"""The mission pipeline: move windows from geometry, the deadline boundary, unreachable targets."""

from __future__ import annotations

import dataclasses

import numpy as np

import pytest

from grammar.command import parse_mission
from grammar.parse import parse_file
from engine.scene import worlds
from engine.mission import MissionSetup, run_mission
from engine.stage import Stage
from engine.motion.vehicles import load_vehicles

DOMAIN = (parse_file(worlds.domain_path()),)
(ROBOT,) = load_vehicles(worlds.vehicles_path())


def run(index, tmp_path, upper: float = 3600, vehicle=ROBOT, until=Stage.PLAN, **options):
    command = parse_mission(f'["robot", "move-and-water", "plant", "hallway", (0,{upper})]')
    return run_mission(MissionSetup(command, DOMAIN, index, (vehicle,), tmp_path, **options),
                       until)


def test_every_move_lasts_at_least_its_leg_and_never_overlaps_a_watering(coarse_office_index,
                                                                           tmp_path):
    mission = run(coarse_office_index, tmp_path)
    assert mission.feasible
    qsp, problem = mission.plan.qsp, mission.problem
    at = {e.id: e.earliest for e in qsp.events}
    moves = [e for e in qsp.episodes if e.activity == "move"]
    assert len(moves) == len(problem.legs) == 6
    ordered = sorted(qsp.episodes, key=lambda e: at[e.start])
    for before, after in zip(ordered, ordered[1:]):
        assert at[after.start] >= at[before.end] - 1e-9
    for move, leg in zip(sorted(moves, key=lambda e: at[e.start]), problem.legs):
        assert at[move.end] - at[move.start] >= leg / ROBOT.top_speed - 0.01
    # Every leg, every watering, and each later move strictly (1 ms) after the watering before it.
    assert max(at.values()) == pytest.approx(sum(problem.move_seconds) + 6 * 2 + 5 * 0.001,
                                             abs=1e-6)


def test_the_deadline_boundary_is_what_the_robot_needs(coarse_office_index, tmp_path):
    least = run(coarse_office_index, tmp_path).least_duration
    assert run(coarse_office_index, tmp_path, upper=round(least + 0.01, 2)).feasible
    # The planner's boundary, without the advice's trials (tests/engine/test_mission_advice.py).
    late = run(coarse_office_index, tmp_path, upper=round(least - 0.5, 2), advise=False)
    assert not late.feasible and late.beyond_deadline
    document = late.to_json()
    assert document["status"] == "infeasible" and document["conflict"]
    assert document["relaxation"]["text"] and document["least_duration_s"] == least


def test_an_unreachable_target_makes_the_mission_infeasible_before_planning(
        coarse_office_index, tmp_path):
    wide = dataclasses.replace(ROBOT, radius=1.3)   # wider than the hallways
    mission = run(coarse_office_index, tmp_path, vehicle=wide, until=Stage.MODEL)
    assert not mission.feasible and mission.plan is None and mission.problem.unreachable
    assert mission.model is not None and "map.png" in mission.files
    document = mission.to_json()
    assert document["status"] == "infeasible" and document["unreachable"][0]["cause"]


def test_the_map_leaves_no_quarter_of_the_plan_blank(coarse_office_index, tmp_path):
    from matplotlib.image import imread

    mission = run(coarse_office_index, tmp_path, until=Stage.MODEL)
    pixels = imread(mission.files["map.png"])[..., :3]
    height, width = pixels.shape[:2]
    plan = pixels[:, : int(width * 0.75)]   # the legend and the tour list take the right
    inked = (plan < 0.9).any(axis=2)
    h, w = inked.shape
    for quarter in (inked[: h // 2, : w // 2], inked[: h // 2, w // 2:],
                    inked[h // 2:, : w // 2], inked[h // 2:, w // 2:]):
        assert quarter.mean() > 0.02
    # The tour is drawn in its blue along each leg's free path.
    blue = (np.abs(pixels - np.array([0x1f, 0x77, 0xb4]) / 255).max(axis=2) < 0.08)
    assert blue.sum() > 500


def test_doors_narrower_than_the_robot_make_the_mission_infeasible_naming_the_room(tmp_path):
    from engine.scene.query import SceneIndex
    from engine.scene.worlds import builder

    plan = builder.read_floor_plan(worlds.floor_plan_path("office"))
    narrow = dataclasses.replace(plan.coarser(floor_cell=1.0, wall_cell=1.0), doors=tuple(
        dataclasses.replace(d, width=0.78) if d.width == 1.2 else d for d in plan.doors))
    index = SceneIndex(builder.build(narrow))
    command = parse_mission('["robot", "move-and-water", "plant", "office", (0,3600)]')
    mission = run_mission(MissionSetup(command, DOMAIN, index, (ROBOT,), tmp_path), Stage.PLAN)
    assert not mission.feasible and mission.plan is None
    causes = {index.scene.nodes[u.room].name: u.cause for u in mission.problem.unreachable}
    assert set(causes) == {"office-3", "office-8"}
    for room, cause in causes.items():
        assert cause.startswith(f"the way from the start into {room} is 0.7")
        assert cause.endswith("wide at its narrowest; robot1 needs 0.90 m")
