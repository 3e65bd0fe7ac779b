"""The built-in worlds: floor plans shipped as package data, built once and cached on disk.

Owns world names, the cache (where it is, when an entry is stale), opening a world by name or a
spark-dsg file by path, and a scene's words (its labels.yaml, as a grammar.words.Lexicon).
Building is engine/scene/worlds/builder.py's; reading files is engine/scene/dsg.py's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import logging
import os
import time
from pathlib import Path

from grammar.words import DEFAULT, Lexicon, did_you_mean

from engine.cache import DamagedEntry, rebuilt_note, unwritable_note
from engine.scene import dsg
from engine.scene.dsg import SceneGraph, SceneGraphError

__all__ = ["WORLDS", "world_names", "cache_dir", "world_key", "cache_path", "load_world",
           "open_scene", "rules_path", "floor_plan_path", "domain_path", "vehicles_path"]

WORLDS = Path(__file__).parent


def world_names() -> tuple[str, ...]:
    """The built-in worlds: the folders here that hold a ``floorplan.yaml``.

    >>> "office" in world_names()
    True
    """
    return tuple(sorted(p.parent.name for p in WORLDS.glob("*/floorplan.yaml")))


def floor_plan_path(name: str) -> Path:
    """The floor-plan description of a built-in world."""
    return WORLDS / name / "floorplan.yaml"


def rules_path(name: str) -> Path:
    """The room-classification rules kept beside a world (``rooms.yaml``)."""
    return WORLDS / name / "rooms.yaml"


def domain_path(name: str = "office") -> Path:
    """The RMPL domain (the prior knowledge) shipped with a built-in world."""
    return WORLDS / name / "domain.rmpl"


def vehicles_path(name: str = "office") -> Path:
    """The vehicles file shipped with a built-in world."""
    return WORLDS / name / "vehicles.yaml"


def cache_dir() -> Path:
    """``$GROUNDPLAN_CACHE``, else ``$XDG_CACHE_HOME/groundplan``, else ``~/.cache/groundplan``."""
    if os.environ.get("GROUNDPLAN_CACHE"):
        return Path(os.environ["GROUNDPLAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "groundplan"


def world_key(name: str) -> str:
    """A digest of everything a built world depends on: its floor plan, the builder, the writer."""
    import spark_dsg

    digest = hashlib.sha256()
    # The builder's source by path: importing it (and trimesh) is only needed to build.
    for path in (floor_plan_path(name), WORLDS / "builder.py", Path(dsg.__file__)):
        digest.update(path.read_bytes())
    version = getattr(spark_dsg, "version", "")
    # spark_dsg.version is a function: its str() holds a memory address, new in every process.
    digest.update(str(version() if callable(version) else version).encode())
    return digest.hexdigest()[:16]


def cache_path(name: str) -> Path:
    """Where the current build of a world is cached (it may not exist yet)."""
    return cache_dir() / f"{name}-{world_key(name)}.sparkdsg"


def _unknown_world(name: str) -> SceneGraphError:
    close = did_you_mean(name, world_names())
    hint = f"; did you mean {close}?" if close else ""
    return SceneGraphError(f"no built-in world or file named {name!r} (worlds: "
                           f"{', '.join(world_names())}){hint}")


# Seconds after which another build's cache entry is removed.
_STALE_AFTER = 24 * 3600.0

# A build (a cold cache) takes seconds: said on the faces' progress logger (see engine.mission).
_PROGRESS = logging.getLogger("groundplan.progress")


def labels_path(scene: SceneGraph) -> Path | None:
    """The ``labels.yaml`` of a scene: its built-in world's, or the one beside its file."""
    if scene.source is None:
        return None
    source = Path(scene.source)
    for name in world_names():
        if source.parent == cache_dir() and source.name.startswith(f"{name}-"):
            path = WORLDS / name / "labels.yaml"
            return path if path.is_file() else None
    beside = source.with_name("labels.yaml")
    return beside if beside.is_file() else None


def lexicon(scene: SceneGraph) -> Lexicon:
    """The words for a scene: grammar's defaults, the engine's room words, the scene's labels.

    Raises
    ------
    grammar.words.LexiconError
        For a labels file that cannot be read (naming file:line).
    """
    words = _base_lexicon()
    path = labels_path(scene)
    if path is not None:
        words = words.merged(Lexicon.from_yaml(path.read_text(encoding="utf-8"), str(path)))
    return words


@functools.cache
def _base_lexicon() -> Lexicon:
    path = WORLDS / "labels.yaml"
    return DEFAULT.merged(Lexicon.from_yaml(path.read_text(encoding="utf-8"), str(path)))


def load_world(name: str) -> SceneGraph:
    """A built-in world, from the cache when its entry is current, else built and cached.

    The cache keeps the mesh apart from the graph (``.mesh.npz`` beside the ``.sparkdsg``): a
    question is answered without reading it, a mission reads it when it needs obstacles. The
    mesh is a checked entry (engine.cache) whose key holds the world's key and the digest of the
    graph file beside it, so that the pair is checked at every load. A damaged entry is built
    again, and a cache folder that cannot be written leaves the world built but not kept; the
    scene's ``notes`` say either in one line.

    Raises
    ------
    SceneGraphError
        When there is no such world, or its floor plan is wrong (builder.WorldError).
    """
    if name not in world_names():
        raise _unknown_world(name)
    path = cache_path(name)
    mesh_path = path.with_suffix(".mesh.npz")
    note = ""
    if path.is_file():
        try:
            mesh_file = dsg.MeshFile(mesh_path, _mesh_key(name, path))
            if mesh_file.check():
                return dsg.load_scene_graph(path, mesh_file=mesh_file)
        except DamagedEntry as damage:
            note = rebuilt_note(damage)
        except SceneGraphError:
            note = rebuilt_note(DamagedEntry(path, "spark-dsg cannot read it"))
    from engine.scene.worlds import builder

    _PROGRESS.info("building the %s world (its cache is %s)", name,
                   "damaged" if note else "empty or stale")
    scene = builder.build(builder.read_floor_plan(floor_plan_path(name)))
    try:
        dsg.write_spark(dsg.to_spark(scene.with_mesh(None)), path)
        mesh_file = dsg.MeshFile.write(scene.mesh, mesh_path, _mesh_key(name, path))
    except OSError as error:
        built = dsg.from_spark(dsg.to_spark(scene.with_mesh(None)), source=path)
        return dataclasses.replace(built.with_mesh(scene.mesh), notes=built.notes + (
            unwritable_note(path, error, once=False),))
    # Other builds (other versions of groundplan sharing the cache) keep their entries for a
    # day after their last build: removing them at once made two installs rebuild in turn.
    for stale in (*path.parent.glob(f"{name}-*.sparkdsg"), *path.parent.glob(f"{name}-*.npz")):
        with contextlib.suppress(OSError):
            if stale not in (path, mesh_path) and \
                    time.time() - stale.stat().st_mtime > _STALE_AFTER:
                stale.unlink()
    loaded = dsg.load_scene_graph(path, mesh_file=mesh_file)
    return dataclasses.replace(loaded, notes=loaded.notes + (note,)) if note else loaded


def _mesh_key(name: str, graph: Path) -> str:
    """The mesh entry's key: the world's key and the digest of the graph file it goes with."""
    return f"{world_key(name)}|graph sha256 {hashlib.sha256(graph.read_bytes()).hexdigest()}"


def open_scene(world: str | os.PathLike) -> SceneGraph:
    """A built-in world by name, or a spark-dsg file by path.

    Raises
    ------
    SceneGraphError
        For an unknown name (with a did-you-mean) or a file that cannot be used.
    """
    text = os.fspath(world)
    if text in world_names():
        return load_world(text)
    if Path(text).is_file():
        return dsg.load_scene_graph(text)
    if Path(text).suffix or os.sep in text:
        raise FileNotFoundError(2, "no such scene graph file", text)
    raise _unknown_world(text)
