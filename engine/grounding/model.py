"""Algorithm 3's result: the executive's model of a mission, and the YAML file the executive reads.

Owns the ExecutiveModel (vehicles, obstacles, interest regions, start, map bounds, and the safe
regions once the regions stage has put them there) and executive-model.yaml (docs/formats.md);
engine.mapfigure draws it. The space it is built on is engine.grounding.space's. It plans
nothing; files are written atomically.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import shapely
import yaml
from shapely.geometry import Point, Polygon

from engine.files import write_atomic
from engine.grounding.ground import PlannerProblem
from engine.grounding.space import (ConfigurationSpace, InterestRegion, configuration_space,
                                    region_of, target_box)
from engine.grounding.verify import VerifiedMission
from engine.motion.vehicles import Vehicle, vehicles_to_data
from engine.motion.geometry import polygons
from engine.scene.dsg import Layer, SceneGraph
from engine.scene.ids import symbol
from engine.scene.query import SceneIndex

if TYPE_CHECKING:
    import networkx as nx

    from engine.motion.iris_region import SafeRegion

__all__ = ["ExecutiveModel", "build_model", "model_to_data", "write_model"]


@dataclass(frozen=True)
class ExecutiveModel:
    """Everything the executive needs about the world for one mission.

    ``obstacle_source`` says where the obstacles came from ("mesh" or "bounding boxes");
    ``configuration_spaces`` each vehicle's (by name); ``problem`` the grounded mission it was
    built for (its tour and legs), None for a model made by hand; ``rooms`` each room's name and
    outline; ``warnings`` what the model could not do well (no mesh); ``safe_regions`` the
    convex IRIS regions of the first vehicle's free space and ``region_graph`` their overlaps
    (engine.motion.iris.region_graph), both empty until the regions stage runs.
    """

    vehicles: tuple[Vehicle, ...]
    obstacles: tuple[Polygon, ...]
    obstacle_source: str
    interest_regions: tuple[InterestRegion, ...]
    start: tuple[float, float]
    bounds: tuple[float, float, float, float]
    mesh_faces: int
    filtered_faces: int
    delta: float
    configuration_spaces: dict[str, ConfigurationSpace] = field(default_factory=dict)
    problem: PlannerProblem | None = None
    rooms: tuple[tuple[str, Polygon], ...] = ()
    warnings: tuple[str, ...] = ()
    safe_regions: tuple[SafeRegion, ...] = ()
    region_graph: nx.Graph | None = None


def _room_outlines(scene: SceneGraph) -> tuple[tuple[str, Polygon], ...]:
    """Each room's name and outline: its box, else the hull of its places grown by half a metre.

    A box that does not hold the room's own position is a placeholder (Hydra writes 10 cm boxes
    at the origin), not an outline.
    """
    outlines = []
    for room in scene.layer(Layer.ROOMS):
        box = room.box
        if box is not None and shapely.box(box.min[0], box.min[1], box.max[0], box.max[1]).covers(
                Point(room.position[:2])):
            outlines.append((room.name, shapely.box(room.box.min[0], room.box.min[1],
                                                    room.box.max[0], room.box.max[1])))
            continue
        places = [scene.nodes[c].position[:2] for c in scene.children(room.id)
                  if scene.nodes[c].layer is Layer.PLACES]
        if places:
            hull = shapely.MultiPoint(places).convex_hull.buffer(0.5, quad_segs=2)
            outlines.append((room.name, hull))
    return tuple(outlines)


def build_model(verified: VerifiedMission, index: SceneIndex, vehicles: tuple[Vehicle, ...],
                problem: PlannerProblem, *, delta: float = 1.0) -> ExecutiveModel:
    """Algorithm 3 and the interest regions: the executive's model of the mission.

    Obstacles are the mesh faces with a vertex between 5 cm and the agent's height above the
    floor, projected to the floor and merged; a scene graph without a mesh falls back to the
    objects' bounding boxes and says so in the warnings. Each target's interest region is its
    bounding box grown by ``delta``, cut to where the agent can stand facing it.
    """
    scene, targets = index.scene, problem.targets
    agent = vehicles[0]
    spaces = {v.name: configuration_space(scene, v) for v in vehicles}
    space = spaces[agent.name]
    source, faces, filtered = space.obstacle_source, space.mesh_faces, space.kept_faces
    warnings: list[str] = [w for w in (space.note, space.cache_note) if w]
    start_component = space.component_of(problem.start)
    regions = []
    lost = {u.object_id for u in problem.unreachable}
    named = [(t.name, t.id) for t in targets] + [(u.name, u.object_id)
                                                 for u in problem.unreachable]
    for name, node_id in named:
        if not target_box(scene, node_id)[2]:
            warnings.append(f"{name} has no bounding box: its region is drawn around "
                            f"its position")
        region = region_of(space, scene, name, node_id, delta, start_component)
        if region.standing_area < 1e-3 and node_id not in lost:   # those say why already
            warnings.append(f"the interest region of {name} ({symbol(node_id)}) leaves "
                            f"no free space reachable from the start for {agent.name} "
                            f"({2 * agent.radius:.2f} m across) to stand in")
        regions.append(region)

    start = problem.start
    rooms = _room_outlines(scene)
    corners = [np.atleast_2d(start)]
    corners += [np.array(g.bounds).reshape(2, 2) for g in (*space.obstacles,
                                                          *(r.box for r in regions),
                                                          *(o for _, o in rooms))
                if not g.is_empty]
    places = [n.position[:2] for n in scene.layer(Layer.PLACES)]
    if places:
        corners.append(np.asarray(places, dtype=float))
    stacked = np.vstack(corners)
    margin = 0.5
    bounds = (float(stacked[:, 0].min() - margin), float(stacked[:, 1].min() - margin),
              float(stacked[:, 0].max() + margin), float(stacked[:, 1].max() + margin))
    return ExecutiveModel(vehicles, space.obstacles, source, tuple(regions),
                          (float(start[0]), float(start[1])), bounds, faces, filtered, delta,
                          spaces, problem, rooms, tuple(warnings))


def _ring(coordinates) -> list[list[float]]:
    return [[round(float(x), 3), round(float(y), 3)] for x, y in list(coordinates)[:-1]]


def model_to_data(model: ExecutiveModel) -> dict:
    """The model as plain data in the layout of ``executive-model.yaml``."""
    targets = model.problem.targets if model.problem is not None else ()
    stands = {t.id: [round(t.stand[0], 3), round(t.stand[1], 3)] for t in targets}
    data = vehicles_to_data(model.vehicles)
    data.update({
        "start": {v.name: [round(x, 3), round(y, 3)]
                  for v in model.vehicles
                  for x, y in [v.start if v.start is not None and v is not model.vehicles[0]
                               else model.start]},
        "map_bounds": [round(b, 3) for b in model.bounds],
        "obstacle_source": model.obstacle_source,
        "obstacles": [{"exterior": _ring(o.exterior.coords),
                       **({"holes": [_ring(h.coords) for h in o.interiors]} if o.interiors
                          else {})}
                      for o in model.obstacles],
        "interest_regions": [{"name": r.name, "object": symbol(r.object_id),
                              "object_id": r.object_id, "polygon": _ring(r.box.exterior.coords),
                              "standing": [_ring(p.exterior.coords) for p in polygons(r.polygon)],
                              "stand": stands.get(r.object_id),
                              "standing_area": round(r.standing_area, 3)}
                             for r in model.interest_regions],
        "interest_region_delta": model.delta,
    })
    if model.safe_regions:
        data["safe_regions"] = [{"id": r.id, "A": np.round(r.A, 6).tolist(),
                                 "b": np.round(r.b, 6).tolist(),
                                 "vertices": np.round(r.vertices, 4).tolist(),
                                 "area": round(float(r.area), 3)}
                                for r in model.safe_regions]
        graph = model.region_graph
        data["region_edges"] = ([[int(i), int(j)] for i, j in sorted(graph.edges)]
                                if graph is not None else [])
    return data


# libyaml's emitter when PyYAML was built with it: ten times faster on a model of the office.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def write_model(model: ExecutiveModel, path: Path) -> Path:
    """Write ``executive-model.yaml``."""
    text = ("# The executive's model of one mission, written by groundplan (docs/formats.md).\n"
            + yaml.dump(model_to_data(model), Dumper=_DUMPER, sort_keys=False,
                        default_flow_style=None, width=100))
    return write_atomic(path, text.encode())
