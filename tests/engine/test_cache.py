"""engine.cache and the entries built on it: nothing run from a file, nothing trusted unread.

Each kind of damage is done to a real entry (the regions cover, a configuration space, a world's
mesh and graph); the command must give what a cold cache gives (computed again here, apart from
the cache) and say one line about the cache.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely

from engine import cache
from engine.grounding import space as space_module
from engine.grounding.space import configuration_space
from engine.motion import iris
from engine.scene.dsg import load_scene_graph

from office_case import ROBOT

BOUNDS = (0.0, 0.0, 10.0, 8.0)
SEEDS = np.array([[1.0, 1.0], [7.0, 6.0]])
REPOSITORY = Path(__file__).parents[2]


class _Payload:
    """Unpickled, it makes the folder named: the proof that a file's code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.mkdir, (str(self.marker),)


def _pickle_payload(marker: Path) -> bytes:
    return pickle.dumps({"space": _Payload(marker), "regions": [_Payload(marker)]})


def _two_rooms():
    walls = shapely.union_all([shapely.box(4.8, 0, 5.2, 3.5), shapely.box(4.8, 4.5, 5.2, 8),
                               shapely.box(2, 2, 3, 3)])
    return shapely.box(*BOUNDS).difference(walls)


def _regions(result: iris.RegionCover) -> list[list[list[float]]]:
    return [np.round(r.vertices, 9).tolist() for r in result.regions]


def _cache_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if "cache:" in line]


# ---------------------------------------------------------------- the entry formats


def test_an_array_entry_reads_back_what_was_written(tmp_path):
    arrays = {"a": np.arange(6.0).reshape(2, 3), "b": np.array(["x", "yz"]),
              "c": np.zeros((0, 2), dtype=np.int64)}
    cache.write_arrays(tmp_path / "e.npz", "k", arrays)
    read = cache.read_arrays(tmp_path / "e.npz", "k")
    assert read.keys() == arrays.keys()
    assert all(np.array_equal(read[n], arrays[n]) and read[n].dtype == arrays[n].dtype
               for n in arrays)
    with np.load(tmp_path / "e.npz", allow_pickle=False) as plain:   # an ordinary npz
        assert json.loads(str(plain["_entry"]))["key"] == "k"
    assert cache.read_arrays(tmp_path / "missing.npz", "k") is None
    assert cache.check_arrays(tmp_path / "e.npz", "k") and not cache.check_arrays(
        tmp_path / "missing.npz", "k")


def _edit_npz(path: Path) -> None:
    """Change one array and keep the entry's header: the digest no longer matches."""
    with np.load(path, allow_pickle=False) as stored:
        arrays = {n: stored[n] for n in stored.files}
    name = next(n for n in arrays if n != "_entry" and arrays[n].dtype.kind == "f"
                and arrays[n].size)
    arrays[name] = arrays[name] + 1.0
    with open(path, "wb") as stream:
        np.savez(stream, **arrays)


def _damage(path: Path, kind: str, other: Path | None, marker: Path) -> None:
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[:len(data) // 2])
    elif kind == "random bytes":
        path.write_bytes(np.random.default_rng(19).bytes(len(data)))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "wrong digest" and path.suffix == ".json":
        document = json.loads(data)
        document["content"]["regions"] = document["content"]["regions"][:3]
        path.write_text(json.dumps(document))
    elif kind == "wrong digest":
        _edit_npz(path)
    elif kind == "another key's content":
        shutil.copyfile(other, path)
    elif kind == "a pickle planted":
        path.write_bytes(_pickle_payload(marker))
    else:
        raise AssertionError(kind)


KINDS = ("truncated", "random bytes", "empty", "wrong digest", "another key's content",
         "a pickle planted")


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_array_entry_is_refused_and_runs_nothing(tmp_path, kind):
    path, other, marker = tmp_path / "e.npz", tmp_path / "o.npz", tmp_path / "ran"
    cache.write_arrays(path, "k", {"v": np.linspace(0, 1, 50)})
    cache.write_arrays(other, "other", {"v": np.linspace(0, 1, 50)})
    _damage(path, kind, other, marker)
    with pytest.raises(cache.DamagedEntry) as damage:
        cache.read_arrays(path, "k")
    assert not marker.exists()
    if kind != "wrong digest":   # the header alone cannot see an edited array
        with pytest.raises(cache.DamagedEntry):
            cache.check_arrays(path, "k")
    assert str(path) in str(damage.value)
    assert len(cache.rebuilt_note(damage.value).splitlines()) == 1


def test_a_pickled_object_array_is_refused(tmp_path):
    marker = tmp_path / "ran"
    with open(tmp_path / "e.npz", "wb") as stream:
        np.savez(stream, _entry=np.array("{}"), v=np.array([_Payload(marker)], dtype=object))
    with pytest.raises(cache.DamagedEntry):
        cache.read_arrays(tmp_path / "e.npz", "k")
    assert not marker.exists()


def test_no_file_is_read_with_pickle_anywhere_in_the_project():
    sources = [p for folder in ("engine", "console", "grammar", "bench")
               for p in (REPOSITORY / folder).rglob("*.py")]
    assert sources
    for path in sources:
        text = path.read_text(encoding="utf-8")
        assert "import pickle" not in text and "pickle.load" not in text, path
        assert "allow_pickle=True" not in text, path
        for line in text.splitlines():
            if "np.load(" in line:
                assert "allow_pickle=False" in line, f"{path}: {line.strip()}"


# ---------------------------------------------------------------- the cover's key


def test_the_same_area_written_differently_is_another_key_and_gets_its_own_cover(tmp_path):
    free = _two_rooms()
    shell = list(free.exterior.coords)[:-1]
    rotated = shapely.Polygon(shell[3:] + shell[:3], [r.coords for r in reversed(free.interiors)])
    assert rotated.equals(free) and shapely.to_wkb(rotated) != shapely.to_wkb(free)
    assert iris.cover_key(free, SEEDS, BOUNDS, 0.45) != iris.cover_key(rotated, SEEDS, BOUNDS,
                                                                       0.45)
    iris.cached_cover(tmp_path, free, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    read = iris.cached_cover(tmp_path, rotated, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    assert _regions(read) == _regions(iris.cover(rotated, SEEDS, BOUNDS, target_fraction=0.9))
    assert len(list(tmp_path.glob("regions-*.json"))) == 2


@pytest.mark.parametrize("library", ["numpy", "scipy", "shapely"])
def test_the_cover_key_holds_the_libraries_versions(library, monkeypatch):
    import importlib

    free = _two_rooms()
    before = iris.cover_key(free, SEEDS, BOUNDS, 0.45)
    monkeypatch.setattr(importlib.import_module(library), "__version__", "0.0.0-other")
    assert iris.cover_key(free, SEEDS, BOUNDS, 0.45) != before


def test_the_cover_key_holds_the_geos_version(monkeypatch):
    free = _two_rooms()
    before = iris.cover_key(free, SEEDS, BOUNDS, 0.45)
    monkeypatch.setattr(shapely, "geos_version_string", "0.0.0")
    assert iris.cover_key(free, SEEDS, BOUNDS, 0.45) != before


# ---------------------------------------------------------------- the regions entry


@pytest.fixture(scope="module")
def fresh_cover():
    """The cover as a cold cache computes it (no cache involved)."""
    return iris.cover(_two_rooms(), SEEDS, BOUNDS, target_fraction=0.9)


def _never(*args, **kwargs):
    raise AssertionError("the cover was recomputed")


@pytest.mark.parametrize("kind", (*KINDS, "an empty regions list, unchecked",
                                  "a regions list cut to 3, unchecked"))
def test_a_damaged_regions_entry_is_recomputed_with_one_line(tmp_path, kind, fresh_cover,
                                                             monkeypatch):
    free, marker = _two_rooms(), tmp_path / "ran"
    iris.cached_cover(tmp_path / "other", free, SEEDS, BOUNDS, 0.5, target_fraction=0.9)
    (other,) = (tmp_path / "other").glob("regions-*.json")
    iris.cached_cover(tmp_path, free, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    (entry,) = tmp_path.glob("regions-*.json")
    if kind.endswith("unchecked"):   # the old format: the document itself, no digest
        document = iris.to_json(fresh_cover, digits=None)
        document["regions"] = [] if "empty" in kind else document["regions"][:3]
        entry.write_text(json.dumps(document))
    else:
        _damage(entry, kind, other, marker)
    again = iris.cached_cover(tmp_path, free, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    assert not marker.exists()
    assert _regions(again) == _regions(fresh_cover)
    assert again.cache_note.startswith(f"cache: {entry.name} was damaged")
    assert len(again.cache_note.splitlines()) == 1
    monkeypatch.setattr(iris, "cover", _never)   # the entry was replaced by a good one
    kept = iris.cached_cover(tmp_path, free, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    assert _regions(kept) == _regions(fresh_cover) and kept.cache_note == ""


def test_an_unwritable_regions_folder_computes_and_says_so_once(tmp_path, fresh_cover):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder should be")
    free = _two_rooms()
    first = iris.cached_cover(blocker / "cache", free, SEEDS, BOUNDS, 0.45, target_fraction=0.9)
    second = iris.cached_cover(blocker / "cache", free, SEEDS, BOUNDS, 0.5, target_fraction=0.9)
    assert _regions(first) == _regions(fresh_cover)
    assert first.cache_note.startswith("cache: cannot write in ") and "not kept" in \
        first.cache_note
    assert second.regions and second.cache_note == ""   # said once


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_regions_folder_computes_and_says_so(tmp_path, fresh_cover):
    folder = tmp_path / "cache"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        result = iris.cached_cover(folder, _two_rooms(), SEEDS, BOUNDS, 0.45,
                                   target_fraction=0.9)
    finally:
        folder.chmod(0o755)
    assert _regions(result) == _regions(fresh_cover) and "cannot write" in result.cache_note


# ---------------------------------------------------------------- the configuration space entry


@pytest.fixture()
def scene_file(coarse_office_file, tmp_path, monkeypatch):
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(tmp_path / "cache"))
    space_module._space.cache_clear()
    yield load_scene_graph(coarse_office_file)
    space_module._space.cache_clear()


@pytest.fixture(scope="module")
def fresh_space(coarse_office_file):
    """The configuration space as a cold cache computes it: from a scene with no file."""
    return configuration_space(dataclasses.replace(load_scene_graph(coarse_office_file),
                                                   source=None), ROBOT)


def _same_space(space, fresh) -> None:
    assert space.free.equals(fresh.free) and space.dilated.equals(fresh.dilated)
    assert len(space.obstacles) == len(fresh.obstacles)
    assert all(a.equals(b) for a, b in zip(space.components, fresh.components))
    points = [ROBOT.start, (20.0, 8.2), (30.0, 12.0)]
    assert np.array_equal(space.distances(points)[0], fresh.distances(points)[0])


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_space_entry_is_rebuilt_with_one_line(scene_file, tmp_path, kind,
                                                        fresh_space):
    marker = tmp_path / "ran"
    configuration_space(scene_file, ROBOT)
    (entry,) = (tmp_path / "cache" / "spaces").glob("*.npz")
    other = tmp_path / "other.npz"
    cache.write_arrays(other, "another key", {"v": np.zeros(3)})
    (entry.with_suffix(".pickle")).write_bytes(_pickle_payload(marker))   # the old name
    _damage(entry, kind, other, marker)
    space_module._space.cache_clear()
    again = configuration_space(scene_file, ROBOT)
    assert not marker.exists()
    _same_space(again, fresh_space)
    assert again.cache_note.startswith(f"cache: {entry.name} was damaged")
    space_module._space.cache_clear()
    kept = configuration_space(scene_file, ROBOT)
    assert kept.cache_note == "" and kept is not again
    _same_space(kept, fresh_space)


def test_a_space_read_back_is_the_space_computed(scene_file, fresh_space):
    configuration_space(scene_file, ROBOT)
    space_module._space.cache_clear()
    read = configuration_space(scene_file, ROBOT)
    _same_space(read, fresh_space)
    assert (read.floor, read.floor_source, read.obstacle_source, read.mesh_faces,
            read.kept_faces, read.note) == (fresh_space.floor, fresh_space.floor_source,
                                             fresh_space.obstacle_source,
                                             fresh_space.mesh_faces, fresh_space.kept_faces,
                                             fresh_space.note)
    assert read.relaxed_free.equals(fresh_space.relaxed_free)
    assert read.footprint.equals(fresh_space.footprint)


# ---------------------------------------------------------------- the mission, acting on it

THESIS = '["robot", "move-and-water", "plant", "hallway", (0,3600)]'


def _mission(world: Path, out: Path) -> tuple[int, dict]:
    from console.cli import main

    stream = io.StringIO()
    code = main(["mission", THESIS, "--world", str(world), "--out", str(out), "--until",
                 "regions", "--json"], out=stream)
    return code, json.loads(stream.getvalue())


@pytest.fixture(scope="module")
def clean_mission(coarse_office_file, tmp_path_factory):
    """The mission with a cache of its own, written from nothing."""
    folder = tmp_path_factory.mktemp("clean")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("GROUNDPLAN_CACHE", str(folder / "cache"))
        space_module._space.cache_clear()
        code, document = _mission(coarse_office_file, folder / "run")
        space_module._space.cache_clear()
    assert code == 0 and document["status"] == "ok"
    assert not _cache_lines("\n".join(document["warnings"]))
    return folder / "cache", document


def test_a_mission_over_planted_pickles_and_a_cut_cover_runs_nothing_and_succeeds(
        clean_mission, coarse_office_file, tmp_path, monkeypatch):
    source, expected = clean_mission
    folder = tmp_path / "cache"
    shutil.copytree(source, folder)
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(folder))
    marker = tmp_path / "ran"
    (space_entry,) = (folder / "spaces").glob("*.npz")
    space_entry.write_bytes(_pickle_payload(marker))
    space_entry.with_suffix(".pickle").write_bytes(_pickle_payload(marker))
    (regions,) = folder.glob("regions-*.json")
    _damage(regions, "wrong digest", None, marker)
    space_module._space.cache_clear()
    code, document = _mission(coarse_office_file, tmp_path / "run")
    space_module._space.cache_clear()
    assert code == 0 and not marker.exists()
    assert document["status"] == "ok" and document["unsafe_targets"] == []
    assert document["safe_regions"] == expected["safe_regions"]
    assert document["covered_fraction"] == expected["covered_fraction"]
    lines = _cache_lines("\n".join(document["warnings"]))
    assert lines == [f"cache: {space_entry.name} was damaged (unreadable: ValueError): rebuilt",
                     f"cache: {regions.name} was damaged (its content does not match its "
                     f"digest): rebuilt"]


def test_a_mission_with_an_unwritable_cache_succeeds_and_says_so_once(clean_mission,
                                                                        coarse_office_file,
                                                                        tmp_path, monkeypatch):
    _, expected = clean_mission
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(blocker / "cache"))
    space_module._space.cache_clear()
    code, document = _mission(coarse_office_file, tmp_path / "run")
    space_module._space.cache_clear()
    assert code == 0 and document["status"] == "ok"
    assert document["safe_regions"] == expected["safe_regions"]
    (line,) = _cache_lines("\n".join(document["warnings"]))
    assert line.startswith(f"cache: cannot write in {blocker}") and line.endswith("not kept")


def test_a_mission_on_a_built_in_world_with_an_unwritable_cache_says_so_once(
        clean_mission, tmp_path, monkeypatch):
    from engine.scene import worlds

    _, expected = clean_mission
    plan = tmp_path / "floorplan.yaml"   # the coarse office of tests/conftest.py, as a world
    plan.write_text(worlds.floor_plan_path("office").read_text()
                    .replace("floor_cell: 0.09", "floor_cell: 1.0")
                    .replace("wall_cell: 0.33", "wall_cell: 1.0"))
    monkeypatch.setattr(worlds, "floor_plan_path", lambda name: plan)
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("GROUNDPLAN_CACHE", str(blocker / "cache"))
    code, document = _mission(Path("office"), tmp_path / "run")
    assert code == 0 and document["status"] == "ok"
    # The built-in world is not the conftest file to the region (147 regions, not 146): what
    # must hold is that every target is safe, as in the clean run.
    assert document["unsafe_targets"] == [] and document["safe_regions"] > 0
    assert [t["id"] for t in document["targets"]] == [t["id"] for t in expected["targets"]]
    (line,) = _cache_lines("\n".join(document["warnings"]))
    assert line.startswith(f"cache: cannot write in {blocker}") and line.endswith("not kept")
