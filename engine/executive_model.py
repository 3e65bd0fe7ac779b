"""Algorithm 3 of the thesis: the executive's model of a mission.

Owns the ExecutiveModel (vehicles, obstacles, interest regions, start, map bounds), its assembly
from engine.geometry's pieces, and its two renderings: the YAML file the executive reads
(docs/formats.md) and the map picture (thesis figure 4.4). It plans nothing; files are written
atomically.
"""

from __future__ import annotations

import functools
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from shapely.geometry import Polygon

from engine.dsg import Layer, SceneGraph, symbol
from engine.files import write_atomic
from engine.geometry import (fill_narrow_holes, interest_region, obstacle_polygons,
                             obstacles_from_boxes, project_triangles, relevant_faces,
                             standing_room)
from engine.ground import PlannerProblem
from engine.query import SceneIndex
from engine.vehicles import Vehicle, vehicles_to_data
from engine.verify import VerifiedMission

__all__ = ["InterestRegion", "ExecutiveModel", "build_model", "model_to_data", "write_model",
           "write_map"]


@dataclass(frozen=True)
class InterestRegion:
    """Where the agent may stand to act on one target: its box grown by delta, in 2D."""

    name: str
    object_id: int
    polygon: Polygon
    standing_area: float


@dataclass(frozen=True)
class ExecutiveModel:
    """Everything the executive needs about the world for one mission.

    ``obstacle_source`` says where the obstacles came from ("mesh" or "bounding boxes");
    ``warnings`` what the model could not do well (no mesh, a region with no room to stand).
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
    warnings: tuple[str, ...] = ()


@functools.lru_cache(maxsize=4)
def _obstacles(scene: SceneGraph, height: float, radius: float
               ) -> tuple[tuple[Polygon, ...], str, int, int, str]:
    """A scene's obstacles for an agent of this size: kept, since every mission needs the same.

    Returns the polygons, their source, the mesh's face count, the faces kept, and a warning.
    """
    mesh = scene.mesh
    if mesh is not None and len(mesh.faces):
        kept = relevant_faces(mesh.vertices, mesh.faces, height)
        obstacles = fill_narrow_holes(obstacle_polygons(
            project_triangles(mesh.vertices, mesh.faces[kept])), radius)
        return obstacles, "mesh", len(mesh.faces), len(kept), ""
    boxed = [n for n in scene.layer(Layer.OBJECTS) if n.box is not None]
    low = np.array([n.box.min for n in boxed], dtype=float).reshape(-1, 3)
    high = np.array([n.box.max for n in boxed], dtype=float).reshape(-1, 3)
    return (obstacles_from_boxes(low, high, height), "bounding boxes", 0, 0,
            f"the scene graph has no mesh: obstacles are the bounding boxes of its {len(boxed)} "
            f"objects, so walls are missing")


def build_model(verified: VerifiedMission, index: SceneIndex, vehicles: tuple[Vehicle, ...],
                     problem: PlannerProblem, *, delta: float = 0.5) -> ExecutiveModel:
    """Algorithm 3 and the interest regions: the executive's model of the mission.

    Obstacles are the mesh faces with a vertex between 5 cm and the agent's height, projected to
    the floor and merged; a scene graph without a mesh falls back to the objects' bounding boxes
    and says so in the warnings. Each target's interest region is its bounding box grown by
    ``delta``; a region left with no room for the agent to stand in is warned about.
    """
    scene, targets = index.scene, problem.targets
    agent = vehicles[0]
    obstacles, source, faces, filtered, note = _obstacles(scene, agent.height, agent.radius)
    warnings: list[str] = [note] if note else []

    regions = []
    for target in targets:
        node = scene.nodes[target.id]
        if node.box is not None:
            low, high = np.array(node.box.min), np.array(node.box.max)
        else:
            low = high = np.array(node.position)
            warnings.append(f"{target.name} has no bounding box: its region is drawn around "
                            f"its position")
        polygon = interest_region(low, high, delta)
        blocked = tuple(o.buffer(agent.radius) for o in obstacles
                        if o.distance(polygon) <= agent.radius)
        area = standing_room(polygon, blocked)
        if area < 1e-3:
            warnings.append(f"the interest region of {target.name} ({symbol(target.id)}) leaves "
                            f"no free space for a {agent.radius} m robot to stand in; "
                            f"try a larger delta than {delta} m")
        regions.append(InterestRegion(target.name, target.id, polygon, area))

    start = problem.start
    points = [np.array(start)] + [np.array(o.bounds).reshape(2, 2) for o in obstacles] + [
        np.array(r.polygon.bounds).reshape(2, 2) for r in regions]
    stacked = np.vstack([np.atleast_2d(p) for p in points])
    margin = 1.0
    bounds = (float(stacked[:, 0].min() - margin), float(stacked[:, 1].min() - margin),
              float(stacked[:, 0].max() + margin), float(stacked[:, 1].max() + margin))
    return ExecutiveModel(vehicles, obstacles, source, tuple(regions),
                          (float(start[0]), float(start[1])), bounds, faces, filtered, delta,
                          tuple(warnings))



def _ring(coordinates) -> list[list[float]]:
    return [[round(float(x), 3), round(float(y), 3)] for x, y in list(coordinates)[:-1]]


def model_to_data(model: ExecutiveModel) -> dict:
    """The model as plain data in the layout of ``executive-model.yaml``."""
    data = vehicles_to_data(model.vehicles)
    data.update({
        "start": {v.name: [round(model.start[0], 3), round(model.start[1], 3)]
                  for v in model.vehicles},
        "map_bounds": [round(b, 3) for b in model.bounds],
        "obstacle_source": model.obstacle_source,
        "obstacles": [{"exterior": _ring(o.exterior.coords),
                       **({"holes": [_ring(h.coords) for h in o.interiors]} if o.interiors
                          else {})}
                      for o in model.obstacles],
        "interest_regions": [{"name": r.name, "object": symbol(r.object_id),
                              "object_id": r.object_id, "polygon": _ring(r.polygon.exterior.coords),
                              "standing_area": round(r.standing_area, 3)}
                             for r in model.interest_regions],
        "interest_region_delta": model.delta,
    })
    return data


# libyaml's emitter when PyYAML was built with it: ten times faster on a model of the office.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def write_model(model: ExecutiveModel, path: Path) -> Path:
    """Write ``executive-model.yaml``."""
    text = ("# The executive's model of one mission, written by groundplan (docs/formats.md).\n"
            + yaml.dump(model_to_data(model), Dumper=_DUMPER, sort_keys=False,
                        default_flow_style=None, width=100))
    return write_atomic(path, text.encode())


def write_map(model: ExecutiveModel, path: Path, title: str = "") -> Path:
    """Draw the model like the thesis' figure 4.4: obstacles black, interest regions green, the
    start pink, axes in metres, a legend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from matplotlib.path import Path as PlotPath
    from matplotlib.patches import PathPatch

    def patch(polygon: Polygon, **style) -> PathPatch:
        rings = [np.asarray(polygon.exterior.coords)] + [np.asarray(r.coords)
                                                         for r in polygon.interiors]
        vertices = np.concatenate(rings)
        codes = np.concatenate([[PlotPath.MOVETO] + [PlotPath.LINETO] * (len(r) - 2)
                                + [PlotPath.CLOSEPOLY] for r in rings])
        return PathPatch(PlotPath(vertices, codes), **style)

    x0, y0, x1, y1 = model.bounds
    width = 10.0
    figure = Figure(figsize=(width, max(3.0, width * (y1 - y0) / max(x1 - x0, 1e-6)) + 0.8),
                    dpi=120)
    axes = figure.add_subplot()
    for obstacle in model.obstacles:
        axes.add_patch(patch(obstacle, facecolor="black", edgecolor="black", linewidth=0.3))
    for region in model.interest_regions:
        axes.add_patch(patch(region.polygon, facecolor="#2ca02c", edgecolor="#1a6e1a",
                             alpha=0.55, linewidth=0.8))
        cx, cy = region.polygon.centroid.coords[0]
        axes.annotate(region.name, (cx, cy), xytext=(0, 9), textcoords="offset points",
                      ha="center", fontsize=7, color="#1a6e1a")
    axes.plot(*model.start, marker="o", markersize=9, color="#ff69b4", markeredgecolor="black",
              linestyle="none")
    axes.set_xlim(x0, x1)
    axes.set_ylim(y0, y1)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(title or f"{len(model.obstacles)} obstacles from the {model.obstacle_source}, "
                            f"{len(model.interest_regions)} interest regions", fontsize=10)
    axes.legend(handles=[Patch(facecolor="black", label="obstacles"),
                         Patch(facecolor="#2ca02c", alpha=0.55, label="interest regions"),
                         axes.lines[-1]],
                labels=["obstacles", "interest regions", "start"], loc="upper left",
                bbox_to_anchor=(1.01, 1.0), fontsize=8)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return write_atomic(path, buffer.getvalue())
