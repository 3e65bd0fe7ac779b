"""Shared test fixtures: the corpus of real files, the repository's own fixtures, the office;
and what keeps a test from depending on the machine: its own cache folder, no time limits.

The office is built coarsely (1 m floor and wall cells) once per test run: the same floor plan,
rooms, objects and places as the built-in world, with a mesh small enough to build in a second.

Each test run gets a fresh ``GROUNDPLAN_CACHE``, shared by its pytest-xdist workers and the
console scripts they start (the cache's writes are atomic, so two workers may fill one entry at
once): an entry left by another build or an earlier run never changes a result, and every run
starts as a newcomer's first one does. Hypothesis runs without its per-example deadline and its
too-slow health check, which a loaded machine would trip.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from engine.scene import worlds
from engine.scene.dsg import SceneGraph, save_scene_graph
from engine.scene.query import SceneIndex
from engine.scene.worlds import builder

FIXTURES = Path(__file__).parent / "fixtures"
REPOSITORY = Path(__file__).parent.parent

settings.register_profile("groundplan", deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("groundplan")

_CACHE = pytest.StashKey[str]()


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput"):
        return   # an xdist worker: its environment is its controller's, the folder made below
    folder = tempfile.mkdtemp(prefix="groundplan-cache-")
    config.stash[_CACHE] = folder
    os.environ["GROUNDPLAN_CACHE"] = folder


def pytest_unconfigure(config: pytest.Config) -> None:
    if _CACHE in config.stash:
        shutil.rmtree(config.stash[_CACHE], ignore_errors=True)


@pytest.fixture(scope="session")
def corpus() -> Path:
    """The folder named by GROUNDPLAN_CORPUS; tests that need it skip when it is unset."""
    folder = os.environ.get("GROUNDPLAN_CORPUS")
    if not folder:
        pytest.skip("GROUNDPLAN_CORPUS is unset: the corpus of real files is not available")
    path = Path(folder)
    if not path.is_dir():
        pytest.fail(f"GROUNDPLAN_CORPUS={folder} is not a folder")
    return path


@pytest.fixture(scope="session")
def fixtures() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def office_domain_file() -> Path:
    """The office's RMPL domain as shipped."""
    return worlds.domain_path()


@pytest.fixture(scope="session")
def coarse_office() -> SceneGraph:
    """The office world, coarsely meshed (tests must not change it)."""
    plan = builder.read_floor_plan(worlds.floor_plan_path("office"))
    return builder.build(plan.coarser(floor_cell=1.0, wall_cell=1.0))


@pytest.fixture(scope="session")
def coarse_office_index(coarse_office: SceneGraph) -> SceneIndex:
    return SceneIndex(coarse_office)


@pytest.fixture(scope="session")
def coarse_office_file(coarse_office: SceneGraph, tmp_path_factory) -> Path:
    """The coarse office as a spark-dsg file: a mission reads it like any world."""
    path = tmp_path_factory.mktemp("world") / "office.sparkdsg"
    save_scene_graph(coarse_office, path)
    return path
