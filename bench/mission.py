"""Bridge benchmarks: algorithm 3's face filter and obstacle merge on the office mesh, the
whole office mission to the executive model once the world is cached (as a new process:
bench/startup.py's ``process-mission-model``).

The face filter's baseline is the literal per-face loop of the thesis; the merge and the mission
have no baseline (their targets are absolute). The folders the missions write are removed when
the benchmarks end.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

from bench.harness import Case, register
from grammar.command import parse_mission
from grammar.symbols import MISSION_EXAMPLE
from engine.scene import worlds
from engine.scene.dsg import SceneGraph
from engine.motion.geometry import (obstacle_polygons, project_triangles, relevant_faces,
                             relevant_faces_by_loop)
from engine.stage import Stage
from engine.session import Session
from engine.motion.vehicles import load_vehicles

_MISSION = parse_mission(MISSION_EXAMPLE)


@functools.cache
def _office() -> SceneGraph:
    return worlds.load_world("office")


def _height() -> float:
    return load_vehicles(worlds.vehicles_path())[0].height


@register("mission-face-filter", repeat=5)
def face_filter() -> Case:
    mesh, height = _office().mesh, _height()
    return Case(size=f"{len(mesh.faces):,} faces",
                run=lambda: relevant_faces(mesh.vertices, mesh.faces, height),
                baseline_name="per-face loop (algorithm 3)",
                baseline=lambda: relevant_faces_by_loop(mesh.vertices, mesh.faces, height))


@register("mission-obstacle-merge", repeat=3)
def obstacle_merge() -> Case:
    mesh = _office().mesh
    kept = relevant_faces(mesh.vertices, mesh.faces, _height())
    triangles = project_triangles(mesh.vertices, mesh.faces[kept])
    return Case(size=f"{len(triangles):,} faces", run=lambda: obstacle_polygons(triangles))


def _folder() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="groundplan-bench-mission-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


@register("mission-office-to-model", repeat=3)
def office_mission() -> Case:
    _office()
    folder = _folder()
    # A fresh Session each run: parsing, verification, grounding, planning, the model, the files.
    return Case(size="6 plants, 666k faces (world cached)",
                run=lambda: Session().mission(_MISSION, out=folder, until=Stage.MODEL))

