"""Model-predictive tracking: a short-horizon QP that follows a reference through safe regions.

Owns the tracking problem (double-integrator dynamics, the vehicle's velocity and acceleration
bounds, each predicted position inside the convex safe regions given for it) and its solve. The
executive gives each predicted position the regions of the steps into and out of it, so that
consecutive positions share a region and the straight segment between them stays in it (no corner
cutting; the parabola between two control steps leaves that segment by at most |a| dt^2 / 8,
2.5 mm at 2 m/s^2 and 0.1 s). The containment is a soft constraint with an exact penalty: when
the vehicle has been pushed outside every region the QP still answers, steering back in.

The problem is condensed once (positions and velocities as affine maps of the accelerations,
the Hessian fixed) and each control step only fills in the start, the reference and the region
rows, then calls Clarabel directly: the same interior-point solver cvxpy would call, without
cvxpy's per-solve canonicalisation, which cost more than the solve itself. It knows no plan and
no schedule.
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse

__all__ = ["Tracker"]

# The price of one metre outside a region, far above any tracking cost (an exact penalty: when
# the regions can hold the prediction, the solution keeps inside them).
_OUTSIDE = 1e4
_VELOCITY_WEIGHT = 0.05
_ACCELERATION_WEIGHT = 0.01
_SOLVED = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)


class Tracker:
    """The tracking QP over the next N accelerations ``a_0..a_{N-1}``:

    minimise   sum_k |p_k - r_k|^2 + w_v |v_k - u_k|^2 + w_a |a_k|^2 + W sum_k s_k
    subject to p_{k+1} = p_k + dt v_k + dt^2/2 a_k,  v_{k+1} = v_k + dt a_k,
               the velocity and acceleration bounds per axis,
               H_k p_k <= h_k + s_k,  s_k >= 0  (k = 1..N).

    Parameters
    ----------
    velocity_bounds, accel_bounds
        ``(2, 2)`` arrays, ``[low, high]`` per axis.
    dt
        The control step (s).
    horizon
        N, the predicted steps.
    rows
        How many half-planes each predicted position may be given (rows with a zero normal are
        unused).

    Raises
    ------
    ValueError
        When the bounds are not ``(2, 2)`` arrays with low < high, or dt, horizon or rows is not
        positive.
    """

    def __init__(self, velocity_bounds: np.ndarray, accel_bounds: np.ndarray, dt: float,
                 horizon: int = 15, rows: int = 24) -> None:
        velocity_bounds = np.asarray(velocity_bounds, dtype=float)
        accel_bounds = np.asarray(accel_bounds, dtype=float)
        for name, bounds in (("velocity_bounds", velocity_bounds),
                             ("accel_bounds", accel_bounds)):
            if bounds.shape != (2, 2) or not (bounds[:, 0] < bounds[:, 1]).all():
                raise ValueError(f"{name} must be a (2, 2) array of [low, high] rows, low < high")
        if dt <= 0 or horizon < 1 or rows < 1:
            raise ValueError("dt, horizon and rows must be positive")
        self.dt, self.horizon, self.rows = float(dt), int(horizon), int(rows)
        self.velocity_bounds, self.accel_bounds = velocity_bounds, accel_bounds
        n = self.horizon
        k = np.arange(1, n + 1)[:, None]
        j = np.arange(n)[None, :]
        # p_k = p_0 + k dt v_0 + Gp a, v_k = v_0 + Gv a (per axis, k = 1..N).
        self._Gp = np.where(j < k, dt * dt * (k - j - 0.5), 0.0)
        self._Gv = np.where(j < k, dt, 0.0)
        self._steps = dt * np.arange(1, n + 1)
        hessian = 2 * (self._Gp.T @ self._Gp + _VELOCITY_WEIGHT * self._Gv.T @ self._Gv
                       + _ACCELERATION_WEIGHT * np.eye(n))
        zeros = np.zeros((n, n))
        self._P = scipy.sparse.triu(scipy.sparse.csc_matrix(np.block([
            [hessian, zeros, zeros], [zeros, hessian, zeros], [zeros, zeros, zeros]])),
            format="csc")
        zero, eye = np.zeros((n, n)), np.eye(n)
        # The rows that never change: velocity bounds, acceleration bounds, slack >= 0.
        self._fixed = np.vstack([
            np.hstack([self._Gv, zero, zero]), np.hstack([-self._Gv, zero, zero]),
            np.hstack([zero, self._Gv, zero]), np.hstack([zero, -self._Gv, zero]),
            np.hstack([eye, zero, zero]), np.hstack([-eye, zero, zero]),
            np.hstack([zero, eye, zero]), np.hstack([zero, -eye, zero]),
            np.hstack([zero, zero, -eye])])
        alo, ahi = accel_bounds[:, 0], accel_bounds[:, 1]
        self._fixed_b = np.concatenate([np.full(n, ahi[0]), np.full(n, -alo[0]),
                                        np.full(n, ahi[1]), np.full(n, -alo[1]), np.zeros(n)])
        # How far the vehicle can be from where it is after k steps, at most.
        self._reach = np.sqrt(2) * np.abs(velocity_bounds).max() * self._steps
        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False
        self._positions = np.zeros((n + 1, 2))
        self._accelerations = np.zeros((n, 2))
        self._outside_by = 0.0

    def solve(self, position: np.ndarray, velocity: np.ndarray, reference: np.ndarray,
              reference_velocity: np.ndarray, normals: np.ndarray,
              offsets: np.ndarray) -> np.ndarray | None:
        """The first acceleration of the optimal plan, or None when the solver fails.

        ``reference`` and ``reference_velocity`` are ``(N, 2)``: where to be at steps 1..N;
        ``normals`` ``(N, rows, 2)`` and ``offsets`` ``(N, rows)`` the half-planes of each step.
        """
        n, Gp, Gv = self.horizon, self._Gp, self._Gv
        p0, v0 = np.asarray(position, dtype=float), np.asarray(velocity, dtype=float)
        free = p0[None, :] + self._steps[:, None] * v0[None, :]     # positions with a = 0
        q = np.concatenate([
            2 * Gp.T @ (free[:, 0] - reference[:, 0])
            + 2 * _VELOCITY_WEIGHT * Gv.T @ (v0[0] - reference_velocity[:, 0]),
            2 * Gp.T @ (free[:, 1] - reference[:, 1])
            + 2 * _VELOCITY_WEIGHT * Gv.T @ (v0[1] - reference_velocity[:, 1]),
            np.full(n, _OUTSIDE)])
        # A half-plane the vehicle cannot reach within k steps cannot bind: left out.
        reach = offsets - np.einsum("nrk,k->nr", normals, p0)
        used = np.any(normals != 0, axis=2) & (reach <= self._reach[:, None])
        step, row = np.nonzero(used)
        nx, ny = normals[step, row, 0], normals[step, row, 1]
        slack = np.zeros((len(step), n))
        slack[np.arange(len(step)), step] = -1.0
        vlo, vhi = self.velocity_bounds[:, 0], self.velocity_bounds[:, 1]
        A = np.vstack([np.hstack([nx[:, None] * Gp[step], ny[:, None] * Gp[step], slack]),
                       self._fixed])
        b = np.concatenate([
            offsets[step, row] - nx * free[step, 0] - ny * free[step, 1],
            np.full(n, vhi[0] - v0[0]), np.full(n, v0[0] - vlo[0]),
            np.full(n, vhi[1] - v0[1]), np.full(n, v0[1] - vlo[1]), self._fixed_b])
        solver = clarabel.DefaultSolver(self._P, q, scipy.sparse.csc_matrix(A), b,
                                        [clarabel.NonnegativeConeT(len(b))], self._settings)
        solution = solver.solve()
        if solution.status not in _SOLVED:
            return None
        z = np.asarray(solution.x)
        ax, ay, s = z[:n], z[n:2 * n], z[2 * n:]
        self._positions = np.vstack([p0, np.stack([free[:, 0] + Gp @ ax,
                                                   free[:, 1] + Gp @ ay], axis=1)])
        self._accelerations = np.stack([ax, ay], axis=1)
        self._outside_by = float(max(s.max(), 0.0))
        return np.array([ax[0], ay[0]])

    def predicted(self) -> np.ndarray:
        """The positions of the last solution, ``(N + 1, 2)``."""
        return self._positions.copy()

    def planned(self) -> np.ndarray:
        """The accelerations of the last solution, ``(N, 2)``."""
        return self._accelerations.copy()

    def outside(self) -> float:
        """How far (m) the last solution's worst predicted position is outside its regions."""
        return self._outside_by
