"""`groundplan regions` and `show regions`: the cover of a world's free space and its graph."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from console.cli import EXIT_OK, main
from console.commands import Console, OutcomeKind
from engine.session import Session

MISSION = "robot move-and-water plant hallway within 0..3600"


def run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    return main(list(argv), out), out.getvalue()


def test_the_regions_document_is_the_cover_and_its_graph(coarse_office_file):
    code, text = run("regions", "--world", str(coarse_office_file), "--json")
    assert code == EXIT_OK
    document = json.loads(text)
    assert {"regions", "edges", "covered_fraction", "seconds"} <= set(document)
    assert 0.9 <= document["covered_fraction"] <= 1
    polygons = [Polygon(r["vertices"]) for r in document["regions"]]
    # Every edge is an overlap of its two regions that holds a disc; no region meets a wall.
    for edge in document["edges"]:
        i, j = edge["regions"]
        assert polygons[i].intersection(polygons[j]).area > 0 and edge["radius"] > 0
    # Each region's H-polytope is its vertices' polygon.
    for region, polygon in zip(document["regions"], polygons):
        A, b = np.array(region["A"]), np.array(region["b"])
        assert (np.array(polygon.exterior.coords) @ A.T <= b + 1e-4).all()   # six digits rounded
        # Vertices and area are rounded to a micrometre: a strip through a narrow gap has an
        # area of a few square centimetres, so the error is its perimeter's, not a share of it.
        assert polygon.area == pytest.approx(region["area"], abs=polygon.length * 1e-6 + 5e-7)
    code, text = run("regions", "--world", str(coarse_office_file))
    assert code == EXIT_OK and text.startswith(f"{len(polygons)} safe regions for robot1")
    assert f"S{len(polygons) - 1} " in text


def test_show_regions_shows_the_last_missions_regions(coarse_office_file, tmp_path,
                                                      monkeypatch):
    monkeypatch.chdir(tmp_path)
    session = Session(str(coarse_office_file))
    console = Console(session)
    assert console.run(f"mission {MISSION}").kind is OutcomeKind.OK
    outcome = console.run("show regions")
    assert outcome.kind is OutcomeKind.OK
    found = outcome.value
    assert found.cover.regions and outcome.text.startswith(
        f"{len(found.cover.regions)} safe regions for robot1")
    # The same cover as `groundplan regions` for the same world and vehicle.
    assert (json.loads(run("regions", "--world", str(coarse_office_file), "--json")[1])["regions"]
            == found.to_json()["regions"])


def test_a_mission_to_its_trajectory_prints_it_and_exits_1_when_it_is_late(coarse_office_file,
                                                                          tmp_path):
    command = '["robot", "move-and-water", "plant", "hallway", (0,{})]'
    code, text = run("mission", command.format(3600), "--world", str(coarse_office_file),
                     "--out", str(tmp_path / "ok"), "--until", "trajectory")
    assert code == EXIT_OK
    assert "regions: " in text and "trajectory: optimal by region-graph, " in text
    assert (tmp_path / "ok" / "trajectory.csv").is_file()
    code, text = run("mission", command.format(45), "--world", str(coarse_office_file),
                     "--out", str(tmp_path / "late"), "--until", "trajectory")
    assert code == 1
    assert "plan: ok" in text and "trajectory: infeasible by region-graph: leg " in text
    assert "s after its window [" in text   # the shortfall, in seconds
