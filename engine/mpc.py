"""Model-predictive tracking: a short-horizon convex QP that follows a reference inside a safe region.

Owns the tracking problem (double-integrator dynamics, the vehicle's velocity and acceleration
bounds, every predicted position inside one convex polygon ``H p <= h``), built once as a
parametric cvxpy problem and re-solved each control step, and the convex polygon itself: the
free cells around the vehicle separated from it by hyperplanes, in the manner of IRIS's first step.
Because every predicted position lies in one convex free polygon, the straight segments between
them do too (no corner cutting). It knows no plan and no schedule.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from engine.simulation import FreeSpace

__all__ = ["SafePolygon", "safe_polygon", "Tracker"]

# Rows of the safe polygon the QP holds (unused rows are 0 <= 1).
ROWS = 24


@dataclass(frozen=True)
class SafePolygon:
    """``{p : normals @ p <= offsets}``: a convex polygon of free space (``ROWS`` rows)."""

    normals: np.ndarray
    offsets: np.ndarray

    def contains(self, points: np.ndarray, slack: float = 1e-7) -> np.ndarray:
        points = np.atleast_2d(points)
        return np.all(points @ self.normals.T <= self.offsets + slack, axis=1)


def safe_polygon(free: FreeSpace, position: np.ndarray, reach: float) -> SafePolygon:
    """A convex polygon around ``position``, within ``reach`` of it, that avoids blocked cells.

    The nearest blocked cell still on the vehicle's side gives a hyperplane through its nearest
    point, normal to the direction to the vehicle; the cells it puts on the far side drop out,
    and so on until none is left (or the rows run out; then the box shrinks to what is
    separated). A blocked cell the vehicle itself stands on is ignored, so a vehicle pushed into
    the margin may still leave it.
    """
    p = np.asarray(position, dtype=float)
    h = free.cell
    lo, hi = p - reach, p + reach
    rows, cols = free.cells(np.array([lo, hi]))
    r0, r1 = rows
    c0, c1 = cols
    window = free.blocked[r0:r1 + 1, c0:c1 + 1]
    cells = np.argwhere(window) + np.array([r0, c0])
    low = free.origin + cells[:, ::-1] * h
    high = low + h
    nearest = np.clip(p, low, high)
    gap = np.linalg.norm(nearest - p, axis=1)
    keep = gap > 1e-9
    low, high, nearest, gap = low[keep], high[keep], nearest[keep], gap[keep]
    normals, offsets = [], []
    budget = ROWS - 4
    while len(gap) and len(normals) < budget:
        k = int(np.argmin(gap))
        n = (nearest[k] - p) / gap[k]
        b = float(n @ nearest[k])
        normals.append(n)
        offsets.append(b)
        # A box lies beyond n @ x <= b when its corner with the least n @ x does.
        corner = np.where(n >= 0, low, high)
        alive = corner @ n < b - 1e-12
        low, high, nearest, gap = low[alive], high[alive], nearest[alive], gap[alive]
    if len(gap):
        # Out of rows: keep to the part of the box the hyperplanes already clear.
        reach = max(float(gap.min()) * 0.99, 1e-3)
        lo, hi = p - reach, p + reach
    box = [(np.array([1.0, 0.0]), hi[0]), (np.array([-1.0, 0.0]), -lo[0]),
           (np.array([0.0, 1.0]), hi[1]), (np.array([0.0, -1.0]), -lo[1])]
    for n, b in box:
        normals.append(n)
        offsets.append(float(b))
    A = np.zeros((ROWS, 2))
    c = np.ones(ROWS)
    A[:len(normals)] = np.array(normals)
    c[:len(offsets)] = np.array(offsets)
    return SafePolygon(A, c)


class Tracker:
    """The tracking QP, built once and re-solved with new parameters each control step.

    minimise   sum_k |p_k - r_k|^2 + w_v |v_k - u_k|^2 + w_a |a_k|^2
    subject to p_{k+1} = p_k + dt v_k + dt^2/2 a_k,  v_{k+1} = v_k + dt a_k,
               the velocity and acceleration bounds per axis,  H p_k <= h  (k = 1..N).

    Parameters
    ----------
    velocity_bounds, accel_bounds
        ``(2, 2)`` arrays, ``[low, high]`` per axis.
    dt
        The control step (s).
    horizon
        N, the predicted steps.

    Raises
    ------
    ValueError
        When the bounds are not ``(2, 2)`` arrays with low < high, or dt or horizon is not positive.
    """

    def __init__(self, velocity_bounds: np.ndarray, accel_bounds: np.ndarray, dt: float,
                 horizon: int = 15) -> None:
        velocity_bounds = np.asarray(velocity_bounds, dtype=float)
        accel_bounds = np.asarray(accel_bounds, dtype=float)
        for name, bounds in (("velocity_bounds", velocity_bounds),
                             ("accel_bounds", accel_bounds)):
            if bounds.shape != (2, 2) or not (bounds[:, 0] < bounds[:, 1]).all():
                raise ValueError(f"{name} must be a (2, 2) array of [low, high] rows, low < high")
        if dt <= 0 or horizon < 1:
            raise ValueError("dt and horizon must be positive")
        self.dt, self.horizon = float(dt), int(horizon)
        n = self.horizon
        self.start = cp.Parameter(4, name="start")
        self.reference = cp.Parameter((n, 2), name="reference")
        self.reference_velocity = cp.Parameter((n, 2), name="reference_velocity")
        self.normals = cp.Parameter((ROWS, 2), name="normals")
        self.offsets = cp.Parameter(ROWS, name="offsets")
        p = cp.Variable((n + 1, 2), name="position")
        v = cp.Variable((n + 1, 2), name="velocity")
        a = cp.Variable((n, 2), name="acceleration")
        constraints = [p[0] == self.start[:2], v[0] == self.start[2:],
                       p[1:] == p[:-1] + dt * v[:-1] + dt * dt / 2 * a,
                       v[1:] == v[:-1] + dt * a,
                       v[1:] >= velocity_bounds[:, 0][None, :],
                       v[1:] <= velocity_bounds[:, 1][None, :],
                       a >= accel_bounds[:, 0][None, :], a <= accel_bounds[:, 1][None, :],
                       self.normals @ p[1:].T <= cp.reshape(self.offsets, (ROWS, 1), order="F")]
        cost = (cp.sum_squares(p[1:] - self.reference)
                + 0.05 * cp.sum_squares(v[1:] - self.reference_velocity)
                + 0.01 * cp.sum_squares(a))
        self.problem = cp.Problem(cp.Minimize(cost), constraints)
        self._acceleration = a
        self._position = p

    def solve(self, position: np.ndarray, velocity: np.ndarray, reference: np.ndarray,
              reference_velocity: np.ndarray, region: SafePolygon) -> np.ndarray | None:
        """The first acceleration of the optimal plan, or None when the QP has no solution.

        ``reference`` and ``reference_velocity`` are ``(N, 2)``: where to be at steps 1..N.
        """
        self.start.value = np.concatenate([position, velocity])
        self.reference.value = reference
        self.reference_velocity.value = reference_velocity
        self.normals.value = region.normals
        self.offsets.value = region.offsets
        try:
            self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return None
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return None
        return np.asarray(self._acceleration.value[0], dtype=float)

    def predicted(self) -> np.ndarray:
        """The positions of the last solution, ``(N + 1, 2)``."""
        return np.asarray(self._position.value, dtype=float)
