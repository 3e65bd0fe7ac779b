"""The configuration space: free space, reachability, standing areas and lower bounds, each checked
against an independent shapely or grid computation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse
import shapely
from scipy.sparse.csgraph import dijkstra

from engine.scene.dsg import Box, Layer, Mesh
from engine.grounding.model import build_model
import engine.grounding.space as space_module
from engine.grounding.space import configuration_space
from engine.motion.geometry import (fill_narrow_holes, obstacle_polygons, project_triangles,
                             relevant_faces)
from engine.grounding.ground import GroundingError, ground_mission
from engine.scene.query import SceneIndex
from engine.grounding.verify import verify

import office_case
from office_case import DOMAIN, ROBOT

START = ROBOT.start


def mission(target="plant", room="hallway", action="move-and-water"):
    return verify(office_case.mission(target, room, action), DOMAIN)


def robot(radius: float):
    return dataclasses.replace(ROBOT, radius=radius)


@pytest.fixture(scope="module")
def index(coarse_office_index) -> SceneIndex:
    return coarse_office_index


@pytest.fixture(scope="module")
def space(index):
    return configuration_space(index.scene, ROBOT)


def _independent_free(space, radius):
    """The building minus every obstacle grown by ``radius`` (shapely's default round buffer)."""
    grown = shapely.union_all([o.buffer(radius) for o in space.obstacles])
    return space.footprint.difference(grown)


def test_free_space_is_the_building_minus_the_obstacles_grown_by_the_radius(space):
    expected = _independent_free(space, ROBOT.radius)
    assert space.free.symmetric_difference(expected).area < 1e-3 * expected.area
    pieces = [g for g in getattr(expected, "geoms", [expected]) if g.area > 1e-6]
    assert len(space.components) == len(pieces)
    assert space.bounds == (0.0, 0.0, 40.0, 30.0)
    assert space.component_of(START) == 0   # the lobby joins the hallways: the largest part


def test_every_room_is_reachable_through_its_door_for_the_shipped_robot(index, space):
    home = space.components[space.component_of(START)]
    for room in index.scene.layer(Layer.ROOMS):
        rect = shapely.box(room.box.min[0], room.box.min[1], room.box.max[0], room.box.max[1])
        assert home.intersection(rect).area > 1.0, room.name


def test_all_ten_office_paintings_have_somewhere_to_stand(index):
    problem = ground_mission(mission("painting", "office", "move-and-inspect"), index, DOMAIN,
                             ROBOT)
    assert len(problem.targets) == 10 and not problem.unreachable


def test_a_robot_wider_than_the_doors_cannot_reach_the_offices_and_says_why(index):
    wide = robot(0.65)
    problem = ground_mission(mission("painting", "office", "move-and-inspect"), index, DOMAIN,
                             wide)
    assert not problem.targets and len(problem.unreachable) == 10
    free = _independent_free(configuration_space(index.scene, wide), 0.65)
    home = next(g for g in getattr(free, "geoms", [free]) if g.covers(shapely.Point(START)))
    for lost in problem.unreachable:
        room = index.scene.nodes[lost.room]
        rect = shapely.box(room.box.min[0], room.box.min[1], room.box.max[0], room.box.max[1])
        assert home.intersection(rect.buffer(-0.2)).area == 0   # cut off, independently
        assert f"into {room.name}" in lost.cause and "robot1 needs 1.30 m" in lost.cause
        width = float(lost.cause.split(" m wide")[0].rsplit(" ", 1)[1])
        assert 1.1 < width < 1.3   # the 1.2 m clear opening, less the frames' strips


@pytest.mark.parametrize("target, action, radius", [
    ("plant", "move-and-water", 0.1),   # thin enough to reach pieces of the box beyond walls
    ("plant", "move-and-water", 0.45),
    ("trashcan", "move-and-empty", 0.45),
])
def test_standing_areas_are_free_inside_the_box_and_on_the_targets_side(index, target, action,
                                                                        radius):
    small = robot(radius)
    verified = mission(target, "hallway", action)
    problem = ground_mission(verified, index, DOMAIN, small)
    model = build_model(verified, index, (small,), problem, delta=1.0)
    space = model.configuration_spaces[small.name]
    grown = shapely.union_all([o.buffer(radius * 0.99) for o in space.obstacles])
    for region, target in zip(model.interest_regions, problem.targets):
        room = index.scene.nodes[target.room]
        rect = shapely.box(room.box.min[0], room.box.min[1], room.box.max[0], room.box.max[1])
        assert region.standing_area > 0
        assert region.polygon.difference(region.box).area < 1e-9
        assert region.polygon.intersection(grown).area < 1e-6
        assert region.polygon.difference(rect).area < 1e-6, target.name   # not next door
        stand = shapely.Point(index.scene.nodes[target.place].position[:2])
        assert region.polygon.buffer(1e-6).covers(stand), target.name   # the plan's place


def test_free_path_lengths_are_lower_bounds_and_tight_against_a_fine_grid(space):
    step = 0.1
    safe = _independent_free(space, ROBOT.radius).buffer(-step)   # segments of a cell stay free
    x0, y0, x1, y1 = space.bounds
    xs, ys = np.arange(x0 + step / 2, x1, step), np.arange(y0 + step / 2, y1, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    shapely.prepare(safe)
    free = shapely.contains_xy(safe, gx, gy)
    ids = -np.ones(free.shape, dtype=int)
    ids[free] = np.arange(free.sum())
    rows, cols, weights = [], [], []
    fi, fj = np.nonzero(free)
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        ti, tj = fi + di, fj + dj
        inside = (ti < free.shape[0]) & (tj >= 0) & (tj < free.shape[1])
        ok = np.zeros_like(inside)
        ok[inside] = free[ti[inside], tj[inside]]
        rows.append(ids[fi[ok], fj[ok]])
        cols.append(ids[ti[ok], tj[ok]])
        weights.append(np.full(ok.sum(), step * np.hypot(di, dj)))
    graph = scipy.sparse.csr_matrix((np.concatenate(weights),
                                     (np.concatenate(rows), np.concatenate(cols))),
                                    shape=(free.sum(),) * 2)
    cells = np.stack([gx[free], gy[free]], axis=1)
    rng = np.random.default_rng(7)
    picks = rng.choice(len(cells), size=12, replace=False)
    grid = dijkstra(graph, directed=False, indices=picks)[:, picks]
    table, paths = space.distances(cells[picks])
    for i in range(len(picks)):
        for j in range(len(picks)):
            straight = np.linalg.norm(cells[picks[i]] - cells[picks[j]])
            assert table[i, j] >= straight - 1e-9
            if np.isfinite(grid[i, j]):
                assert table[i, j] <= grid[i, j] + 1e-9   # never longer than a drivable path
                assert grid[i, j] <= 1.09 * table[i, j] + 0.5   # and not far below one
                path = paths[i][j]
                assert np.allclose(path[0], cells[picks[i]]) and np.allclose(path[-1],
                                                                             cells[picks[j]])
                assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == \
                    pytest.approx(table[i, j], abs=1e-6)


def test_a_start_inside_an_obstacle_names_the_nearest_free_point(index):
    stuck = dataclasses.replace(ROBOT, start=(8.0, 3.0))   # in the wall between two offices
    with pytest.raises(GroundingError, match=r"inside an obstacle.*nearest free point is \("):
        ground_mission(mission(), index, DOMAIN, stuck)
    away = dataclasses.replace(ROBOT, start=(60.0, 3.0))
    with pytest.raises(GroundingError, match=r"off the map"):
        ground_mission(mission(), index, DOMAIN, away)


def test_the_obstacle_filter_is_measured_from_the_floor(index):
    scene = index.scene
    lowered = dataclasses.replace(
        scene, stored_mesh=Mesh(scene.mesh.vertices - np.array([0, 0, 1.5]), scene.mesh.faces,
                                scene.mesh.colors),
        nodes={k: dataclasses.replace(n, box=Box(tuple(np.subtract(n.box.min, (0, 0, 1.5))),
                                                 tuple(np.subtract(n.box.max, (0, 0, 1.5)))))
               if n.box is not None else n for k, n in scene.nodes.items()})
    here, there = configuration_space(scene, ROBOT), configuration_space(lowered, ROBOT)
    assert there.floor == pytest.approx(here.floor - 1.5)
    assert there.free.symmetric_difference(here.free).area < 1e-6
    bare = lowered.with_mesh(None)
    boxes = configuration_space(bare, ROBOT)
    standing = [n for n in bare.layer(Layer.OBJECTS) if n.box.min[2] - boxes.floor < 1.0]
    covered = shapely.union_all(boxes.obstacles)
    for node in standing:
        assert covered.contains(shapely.Point(node.position[:2])), node.name


def _edges(polygons) -> np.ndarray:
    lengths = [np.linalg.norm(np.diff(np.asarray(ring.coords), axis=0), axis=1)
               for p in polygons for ring in (p.exterior, *p.interiors)]
    return np.concatenate(lengths)


def test_obstacle_outlines_are_simplified_without_shrinking(space, index):
    mesh = index.scene.mesh
    kept = relevant_faces(mesh.vertices, mesh.faces, ROBOT.height, floor=space.floor)
    raw = fill_narrow_holes(obstacle_polygons(project_triangles(
        mesh.vertices, mesh.faces[kept]), thickness=space_module._WALL_STRIP), ROBOT.radius)
    before, after = _edges(raw), _edges(space.obstacles)
    # Walls project to 1 mm strips, whose ends leave few stair steps; simplified to 3 mm (the
    # free space stays within 0.02 % of the exact one), no outline gains edges or short ones.
    assert len(after) <= len(before) and (after < 0.02).sum() <= (before < 0.02).sum()
    assert len(raw) == len(space.obstacles)
    for outline, simple in zip(raw, space.obstacles):
        assert simple.buffer(1e-7).contains(outline)
        assert shapely.hausdorff_distance(simple, outline, densify=0.05) < 0.01


def test_a_scene_files_configuration_space_is_kept_on_disk_and_read_back(coarse_office_file,
                                                                          tmp_path, monkeypatch):
    from engine.grounding import space as executive_model
    from engine.scene.dsg import load_scene_graph

    monkeypatch.setenv("GROUNDPLAN_CACHE", str(tmp_path))
    scene = load_scene_graph(coarse_office_file)
    executive_model._space.cache_clear()
    built = configuration_space(scene, ROBOT)
    (entry,) = (tmp_path / "spaces").glob("*.npz")
    executive_model._space.cache_clear()
    read = configuration_space(scene, ROBOT)
    assert read is not built and read.free.equals(built.free)
    assert read.distances([START, (20.0, 8.2)])[0][0, 1] == pytest.approx(
        built.distances([START, (20.0, 8.2)])[0][0, 1])
    entry.write_bytes(b"damaged")
    executive_model._space.cache_clear()
    assert configuration_space(scene, ROBOT).free.equals(built.free)   # rebuilt
    executive_model._space.cache_clear()


def _vehicles_file(path, radius: float):
    import yaml

    from engine.scene import worlds

    data = yaml.safe_load(worlds.vehicles_path().read_text())
    for entry in data["vehicles"].values():
        entry["bounding_box"] = radius
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_vehicle_too_wide_for_every_spot_is_told_it_fits_nowhere(coarse_office_file, index,
                                                                   tmp_path, capsys):
    from console.cli import EXIT_BAD_INPUT, main
    from engine.grounding.space import VehicleFitsNowhereError

    vehicles = _vehicles_file(tmp_path / "wide.yaml", 50.0)
    code = main(["mission", '["robot","move-and-water","plant","hallway",(0,3600)]',
                 "--world", str(coarse_office_file), "--vehicles", str(vehicles),
                 "--out", str(tmp_path / "run"), "--until", "plan"])
    error = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert "fits nowhere" in error and "nearest free point" not in error
    # Acting on the advice: the widest radius it names fits (some free space is left), and 2 cm
    # more does not (an independent shapely check: nothing of the building is that far from
    # every obstacle).
    scene = index.scene
    with pytest.raises(VehicleFitsNowhereError) as caught:
        configuration_space(scene, robot(50.0))
    widest = caught.value.widest
    assert f"{widest:.2f} m" in error
    assert configuration_space(scene, robot(widest)).free.area > 0
    obstacles = shapely.union_all(np.array(configuration_space(scene, ROBOT).obstacles,
                                           dtype=object))
    footprint = configuration_space(scene, ROBOT).footprint
    assert footprint.difference(obstacles.buffer(widest + 0.02)).area == 0
