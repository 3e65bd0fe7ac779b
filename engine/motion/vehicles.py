"""Vehicles: the dynamics and size of each agent, read from the Magellan vehicles file.

Owns the Vehicle type and the reading and writing of the ``vehicles:`` mapping (thesis 6.1.1,
plus ``height``); ``rmpl_vars`` are read once here into the planner's fluents. It does not plan or
simulate anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from grammar.errors import GroundplanError, NotUTF8Error, utf8_text

from engine.motion.geometry import Z_OFFSET
from engine.planning.tpn import Fluent

__all__ = ["Vehicle", "VehiclesError", "load_vehicles", "vehicles_to_data"]


class VehiclesError(GroundplanError, ValueError):
    """A vehicles file that cannot be used, naming the file, the vehicle and the key.

    ``file`` is the vehicles file's path ("" when unknown).
    """

    file: str = ""


@dataclass(frozen=True)
class Vehicle:
    """One agent.

    Attributes
    ----------
    name
        The vehicle's name, as the executive knows it.
    accel_bounds, velocity_bounds
        2 x 2 arrays: row i is [lower, upper] along axis i, in m/s^2 and m/s.
    radius
        The radius of the vehicle's footprint, in metres (the vehicles file's ``bounding_box``
        key, named as in the thesis).
    height
        The vehicle's height in metres: faces above it are not obstacles.
    rmpl_vars
        The RMPL attributes this vehicle's position stands for, such as ``(location robot1)``
        (``robot1.location`` in the file); the first is its location.
    start
        Where the vehicle starts, (x, y) in metres, when the file says; a scene graph without an
        agent layer needs it.
    """

    name: str
    accel_bounds: np.ndarray
    velocity_bounds: np.ndarray
    radius: float
    height: float
    rmpl_vars: tuple[Fluent, ...]
    start: tuple[float, float] | None = None

    @property
    def location(self) -> Fluent | None:
        """The attribute a move's effect sets to the place it drives to (the first of
        ``rmpl_vars``), None when the file names none."""
        return self.rmpl_vars[0] if self.rmpl_vars else None

    @property
    def top_speed(self) -> float:
        """The fastest the vehicle can go, in m/s: each axis at its largest magnitude at once."""
        return float(math.hypot(*np.abs(self.velocity_bounds).max(axis=1)))


def _bounds(value: Any, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float) if isinstance(value, list) else None
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (2, 2) or not np.isfinite(array).all():
        raise VehiclesError(f"{where} must be two [lower, upper] pairs, one per axis, "
                            f"not {value!r}")
    if (array[:, 0] >= array[:, 1]).any():
        raise VehiclesError(f"{where} needs each lower bound below its upper bound, not "
                            f"{value!r}")
    if not (np.abs(array).max(axis=1) > 0).all():
        raise VehiclesError(f"{where} lets the vehicle move on no axis: {value!r}")
    return array


def _positive(value: Any, where: str) -> float:
    number = math.nan
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value) if abs(value) < 1e300 else math.inf   # float() of 10**400 raises
    if not (number > 0 and math.isfinite(number)):
        raise VehiclesError(f"{where} must be a positive number of metres, not {value!r}")
    return number


def _height(value: Any, where: str) -> float:
    height = _positive(value, where)
    if height < Z_OFFSET:
        raise VehiclesError(f"{where} is {height:g} m: below the obstacle filter's floor offset "
                            f"of {Z_OFFSET:g} m, nothing could be an obstacle to it")
    return height


def _state_variables(value: Any, where: str) -> tuple[Fluent, ...]:
    """``robot1.location`` (or a list of such) as the fluents ``(location robot1)``."""
    if not isinstance(value, (str, list, tuple)):
        raise VehiclesError(f"{where} names attributes as OBJECT.ATTRIBUTE, a text or a list of "
                            f"them, not {value!r}")
    texts = (value,) if isinstance(value, str) else tuple(map(str, value))
    variables = []
    for text in texts:
        obj, dot, accessor = text.partition(".")
        if not (obj and dot and accessor):
            raise VehiclesError(f"{where} names an attribute as OBJECT.ATTRIBUTE, "
                                f"e.g. robot1.location, not {text!r}")
        variables.append(Fluent(accessor, obj))
    return tuple(variables)


def load_vehicles(path: str | Path) -> tuple[Vehicle, ...]:
    """Read a vehicles file.

    Raises
    ------
    VehiclesError
        When the file is not YAML, has no ``vehicles:`` mapping, or a vehicle lacks a key or has
        a value of the wrong shape or range (velocity bounds that allow no motion, a height under
        the obstacle filter's offset, a radius not above 0); the message names the file, the
        vehicle and the key, and ``file`` holds the path.
    OSError
        When the file cannot be read.
    """
    try:
        return _read(Path(path))
    except VehiclesError as error:
        error.file = str(path)
        raise


def _read(path: Path) -> tuple[Vehicle, ...]:
    try:
        document = yaml.safe_load(utf8_text(path.read_bytes(), str(path)))
    except NotUTF8Error as error:
        raise VehiclesError(str(error).replace(": error:", ":", 1)) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        place = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        problem = getattr(error, "problem", error)
        raise VehiclesError(f"{place}: not valid YAML: {problem}") from None
    if not isinstance(document, dict) or not isinstance(document.get("vehicles"), dict):
        raise VehiclesError(f"{path}: expected a 'vehicles:' mapping of vehicle names")
    vehicles = []
    for key, entry in document["vehicles"].items():
        where = f"{path}: vehicle {key}"
        if not isinstance(entry, dict):
            raise VehiclesError(f"{where} must be a mapping of its properties")
        missing = [k for k in ("accel_bounds", "velocity_bounds", "bounding_box", "height")
                   if k not in entry]
        if missing:
            raise VehiclesError(f"{where} lacks {', '.join(missing)}")
        start = entry.get("start")
        if start is not None:
            try:
                array = np.asarray(start, dtype=float) if isinstance(start, list) else None
            except (TypeError, ValueError):
                array = None
            if array is None or array.shape != (2,) or not np.isfinite(array).all():
                raise VehiclesError(f"{where}: start must be [x, y] in metres, not {start!r}")
            start = (float(array[0]), float(array[1]))
        vehicles.append(Vehicle(
            name=str(entry.get("name", key)),
            accel_bounds=_bounds(entry["accel_bounds"], f"{where}: accel_bounds"),
            velocity_bounds=_bounds(entry["velocity_bounds"], f"{where}: velocity_bounds"),
            radius=_positive(entry["bounding_box"], f"{where}: bounding_box"),
            height=_height(entry["height"], f"{where}: height"),
            rmpl_vars=_state_variables(entry.get("rmpl_vars", ()), f"{where}: rmpl_vars"),
            start=start,
        ))
    if not vehicles:
        raise VehiclesError(f"{path}: the 'vehicles:' mapping is empty")
    return tuple(vehicles)


def _rmpl_vars_data(variables: tuple[Fluent, ...]) -> str | list[str]:
    """As the file writes them: one ``robot1.location``, or a list."""
    names = [f"{f.obj}.{f.accessor}" for f in variables]
    return names[0] if len(names) == 1 else names


def vehicles_to_data(vehicles: tuple[Vehicle, ...]) -> dict[str, Any]:
    """The ``vehicles:`` mapping as plain data, in the thesis' layout, ready for YAML.

    >>> v = Vehicle("r", np.array([[-2, 2], [-2, 2]]), np.array([[-1, 1], [-1, 1]]), 0.45, 1.0,
    ...             (Fluent("location", "r"),))
    >>> vehicles_to_data((v,))["vehicles"]["r"]["velocity_bounds"]
    [[-1.0, 1.0], [-1.0, 1.0]]
    """
    return {"vehicles": {v.name: {
        "accel_bounds": v.accel_bounds.astype(float).tolist(),
        "bounding_box": v.radius,
        "height": v.height,
        "name": v.name,
        "rmpl_vars": _rmpl_vars_data(v.rmpl_vars),
        "velocity_bounds": v.velocity_bounds.astype(float).tolist(),
        **({"start": list(v.start)} if v.start is not None else {}),
    } for v in vehicles}}
