"""Scene-graph benchmarks: build the office world cold, load it from the cache, ask it a question.

Baselines: ``spark_dsg.DynamicSceneGraph.load`` of the same cached file (the floor for reading
it at all), and the same question answered by a plain scan over every node of the graph.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

from bench.harness import Case, register
from engine.scene import worlds
from engine.scene.dsg import Layer, SceneGraph
from engine.scene.query import SceneIndex, ask

_QUESTION = "plants in hallways?"


def _cached_office() -> tuple[SceneGraph, Path]:
    """The office, built into a cache folder of its own (removed when the process ends)."""
    folder = tempfile.mkdtemp(prefix="groundplan-bench-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    os.environ["GROUNDPLAN_CACHE"] = folder
    scene = worlds.load_world("office")
    return scene, worlds.cache_path("office")


def _spark_load(path: Path):
    import spark_dsg

    return lambda: spark_dsg.DynamicSceneGraph.load(str(path))


def _size(scene: SceneGraph) -> str:
    return (f"{len(scene.mesh.faces):,} faces, {len(scene.nodes):,} nodes")


@register("world-build-office", repeat=3)
def build_office() -> Case:
    scene, path = _cached_office()

    def cold() -> None:
        worlds.cache_path("office").unlink(missing_ok=True)
        worlds.load_world("office")

    return Case(size=_size(scene), run=cold, baseline_name="spark_dsg load",
                baseline=_spark_load(path))


@register("world-load-office", repeat=5)
def load_office() -> Case:
    scene, path = _cached_office()
    return Case(size=_size(scene), run=lambda: worlds.load_world("office"),
                baseline_name="spark_dsg load", baseline=_spark_load(path))


def _scan(scene: SceneGraph, types: dict[int, str]) -> list[int]:
    """The question answered without an index: every node, walking up to its room."""
    found = []
    for node in scene.nodes.values():
        if node.layer is not Layer.OBJECTS or scene.class_name(node.id) != "plant":
            continue
        up = scene.parent(node.id)
        while up is not None and scene.nodes[up].layer is not Layer.ROOMS:
            up = scene.parent(up)
        if up is not None and types[up] == "hallway":
            found.append(node.id)
    return found


@register("world-query-office", repeat=200)
def query_office() -> Case:
    scene, _ = _cached_office()
    index = SceneIndex(scene)
    ask(index, _QUESTION)   # the parser is built once per process, not per question
    types = {room: c.type for room, c in index.classification.items()}
    return Case(size=f"'{_QUESTION}', {len(scene.nodes):,} nodes",
                run=lambda: ask(index, _QUESTION),
                baseline_name="plain scan over all nodes", baseline=lambda: _scan(scene, types))
