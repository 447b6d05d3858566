r"""The decision vector of Problem 1 and the condition blocks built on it.

Layout of z (scaled so that every entry is O(1)):

- every control-point coordinate that is not fixed is a variable,
  :math:`P_{i,b,d} = c_d + L z_k` (c the centre of the scene, L its half size); fixed are the
  start and goal, the points set by a boundary velocity or acceleration, and every
  coordinate on an axis the geofence pins (lo_d == hi_d);
- with a free final time, :math:`t^* = T_0 z_T` and :math:`S = t^{*2} = T_0^2 z_S` (S makes
  the acceleration condition quadratic; the row z_S - z_T^2 = 0 ties them).

A boundary velocity fixes :math:`P_1 = P_0 + v_0 t_i^*/N`, a boundary acceleration
:math:`P_2 = 2 P_1 - P_0 + a_0 t_i^{*2} / (N (N-1))` (and symmetrically at the goal), so with a
free t* those points are affine in z_T and z_S.

Blocks (see :mod:`fleetsync.planner.constraints`) on a piece :math:`[\tau_0, \tau_1]` of a curve, with
:math:`R` the restriction matrix of de Casteljau subdivision and :math:`D` the derivative
matrix, both from :mod:`fleetsync.geometry.bernstein`:

- speed (1a):  :math:`v_{d,\min}^2 t_i^{*2} \le \mathrm{coef}\,\|R D P_i\|^2 \le v_{d,\max}^2 t_i^{*2}`;
- acceleration (1b): :math:`\mathrm{coef}\,\|R D^2 P_i\|^2 \le a_{d,\max}^2 t_i^{*4}`;
- clearance (3): :math:`\mathrm{coef}\,\|R_i P_i - R_j P_j\|^2 \ge E^2` on a piece of the shared
  time grid (the same t for both vehicles; a vehicle that has arrived is held at its goal);
- sphere: :math:`\mathrm{coef}\,\|R P_i - c\|^2 \ge (r + \delta)^2`; cylinder: the same in xy,
  or every control point above the top / below the bottom; box: every control point beyond
  one face (inflated by the clearance delta).

The energy :math:`\sum_i \int_0^{t_i^*} \|x_i''\|^2 dt = \sum_i t_i^{*-3} \sum_d P_{i,d}^\top
D_2^\top G D_2 P_{i,d}` with G the Gram matrix of the degree N-2 Bernstein basis
(:math:`\int_0^1 b_a b_c = w_{ac} / (2N - 3)`, docs/math.md "Problem 1", integral): exact in the control points.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.braking import stop_matrix
from fleetsync.geometry.obstacles import BallKeepOut, KeepOut, Obstacle
from fleetsync.planner.constraints import (
    CasadiExpr,
    LinearBlock,
    SquaredNormBatch,
    SquaredNormBlock,
    TimeTerm,
)
from fleetsync.planner.problem import PlanningProblem

if TYPE_CHECKING:
    import scipy.sparse as sp

__all__ = ["Layout", "gram_matrix", "restriction"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@lru_cache(maxsize=4096)
def _restriction_cached(degree: int, tau0: float, tau1: float) -> FloatArray:
    r = bz.restriction_matrix(degree, tau0, tau1)
    r.setflags(write=False)
    return r


def restriction(degree: int, tau0: float, tau1: float) -> FloatArray:
    """bernstein.restriction_matrix, cached (the grids reuse the same pieces every round)."""
    return _restriction_cached(int(degree), float(tau0), float(tau1))


@lru_cache(maxsize=32)
def gram_matrix(degree: int) -> FloatArray:
    r"""G[a, c] = :math:`\int_0^1 b_{a,M} b_{c,M} d\tau` from the Bernstein product and integral."""
    m1 = degree + 1
    pm = bz.product_matrix(degree, degree)  # (2M+1, (M+1)^2)
    g = bz.integral(pm).reshape(m1, m1)
    g.setflags(write=False)
    return g


@lru_cache(maxsize=32)
def _derivative2(degree: int) -> FloatArray:
    return bz.derivative_matrix(degree - 1) @ bz.derivative_matrix(degree)


@dataclass(frozen=True)
class VehicleMap:
    """Control points of one vehicle as an affine map of its local columns of z.

    ``points = (dense @ z[cols] + const).reshape(N+1, 3)``.
    """

    dense: FloatArray  # ((N+1)*3, nloc)
    const: FloatArray  # ((N+1)*3,)
    cols: IntArray  # (nloc,)


class Layout:
    """Variables of z, control-point maps and the condition blocks (module docstring).

    Parameters
    ----------
    problem : PlanningProblem
    t_ref : float
        Reference final time T_0 (the initial guess of t*, or the fixed t*), s.
    """

    def __init__(self, problem: PlanningProblem, t_ref: float) -> None:
        p = problem
        self.problem = p
        n, big_n = p.n, p.degree
        self.n, self.N = n, big_n
        self.free_time = p.t_final is None
        self.t_ref = float(t_ref)
        pts = np.concatenate([p.starts, p.goals])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.center = 0.5 * (lo + hi)
        self.scale = max(float(0.5 * np.max(hi - lo)), p.clearance, 1.0)
        self._held = p.holds_still
        pinned = np.zeros(3, dtype=bool)
        if p.geofence is not None:
            pinned = p.geofence[0] == p.geofence[1]
        self.pinned = pinned
        fixed = self._fixed_points()
        index = -np.ones((n, big_n + 1, 3), dtype=np.int64)
        k = 0
        for i in range(n):
            for b in range(big_n + 1):
                if fixed[i, b]:
                    continue
                for d in range(3):
                    if not pinned[d]:
                        index[i, b, d] = k
                        k += 1
        self.n_position = k
        self.position_index = index
        self.i_t = self.i_s = -1
        if self.free_time:
            self.i_t, self.i_s = k, k + 1
            k += 2
        self.nz = k
        self.maps = tuple(self._vehicle_map(i) for i in range(n))
        # the maps padded to one width, for blocks built many at once
        width = max(vm.cols.size for vm in self.maps)
        self._dense = np.zeros((n, big_n + 1, 3 * width))
        self._cols = -np.ones((n, width), dtype=np.int64)
        self._const = np.stack([vm.const.reshape(big_n + 1, 3) for vm in self.maps])
        for i, vm in enumerate(self.maps):
            q = vm.cols.size
            padded = np.zeros((big_n + 1, 3, width))
            padded[:, :, :q] = vm.dense.reshape(big_n + 1, 3, q)
            self._dense[i] = padded.reshape(big_n + 1, 3 * width)
            self._cols[i, :q] = vm.cols
        self._width = width

    # ------------------------------------------------------------------ layout

    def _fixed_points(self) -> NDArray[np.bool_]:
        p, big_n = self.problem, self.N
        fixed = np.zeros((self.n, big_n + 1), dtype=bool)
        fixed[:, 0] = fixed[:, big_n] = True
        fixed[self._held] = True  # the constant curve at its start
        fixed[:, 1] |= np.all(np.isfinite(p.start_velocities), axis=1)
        fixed[:, big_n - 1] |= np.all(np.isfinite(p.goal_velocities), axis=1)
        fixed[:, 2] |= np.all(np.isfinite(p.start_accelerations), axis=1)
        fixed[:, big_n - 2] |= np.all(np.isfinite(p.goal_accelerations), axis=1)
        return fixed

    def _vehicle_map(self, i: int) -> VehicleMap:
        p, big_n = self.problem, self.N
        own = self.position_index[i]
        cols = [int(c) for c in own.ravel() if c >= 0]
        time_cols = [self.i_t, self.i_s] if self.free_time else []
        allcols = cols + time_cols
        where = {c: q for q, c in enumerate(allcols)}
        nloc = len(allcols)
        dense = np.zeros((big_n + 1, 3, nloc))
        const = np.zeros((big_n + 1, 3))
        pinned_value = p.geofence[0] if p.geofence is not None else np.zeros(3)
        for b in range(big_n + 1):
            for d in range(3):
                c = own[b, d]
                if c >= 0:
                    dense[b, d, where[int(c)]] = self.scale
                    const[b, d] = self.center[d]
                elif self.pinned[d] and 0 < b < big_n:
                    const[b, d] = pinned_value[d]
        if self._held[i]:
            # every control point at the start, independent of t*: a determined curve
            const[:] = p.starts[i]
            return VehicleMap(
                np.zeros(((big_n + 1) * 3, 0)), const.reshape(-1), np.zeros(0, dtype=np.int64)
            )
        # end points and boundary conditions (affine in t*, t*^2 when the time is free)
        dense[0], const[0] = 0.0, p.starts[i]
        dense[big_n], const[big_n] = 0.0, p.goals[i]
        t_fixed = None if self.free_time else float(p.t_final + p.arrival_offsets[i])
        it = where.get(self.i_t)
        i_s = where.get(self.i_s)

        def time_row(vec: FloatArray, power: int) -> tuple[FloatArray, FloatArray]:
            """vec * t^power as (dense (3, nloc), const (3,))."""
            drow = np.zeros((3, nloc))
            if t_fixed is not None:
                return drow, vec * t_fixed**power
            col = it if power == 1 else i_s
            drow[:, col] = vec * self.t_ref**power
            return drow, np.zeros(3)

        n1 = big_n
        for side, b0, b1, b2, vel, acc in (
            ("start", 0, 1, 2, p.start_velocities[i], p.start_accelerations[i]),
            ("goal", big_n, big_n - 1, big_n - 2, p.goal_velocities[i], p.goal_accelerations[i]),
        ):
            sign = 1.0 if side == "start" else -1.0
            if np.all(np.isfinite(vel)):
                dr, cr = time_row(sign * vel / n1, 1)
                dense[b1], const[b1] = dr, const[b0] + cr
            if np.all(np.isfinite(acc)):
                dr, cr = time_row(acc / (n1 * (n1 - 1)), 2)
                dense[b2] = 2.0 * dense[b1] - dense[b0] + dr
                const[b2] = 2.0 * const[b1] - const[b0] + cr
        return VehicleMap(
            dense.reshape((big_n + 1) * 3, nloc),
            const.reshape(-1),
            np.asarray(allcols, dtype=np.int64),
        )

    @property
    def determined(self) -> NDArray[np.bool_]:
        """Per vehicle: True if its curve has no free coordinate (fixed by t* and its
        boundary conditions, e.g. degree 3 with both boundary velocities given)."""
        return np.array([vm.cols.size == 0 for vm in self.maps], dtype=bool)

    @property
    def shape_fixed(self) -> NDArray[np.bool_]:
        """Per vehicle: True if its control points depend on no variable, not even a free t*
        (every point fixed by the end points and boundary conditions, the velocities and
        accelerations zero or absent): only the time along the curve may change."""
        return np.array([not np.any(vm.dense) for vm in self.maps], dtype=bool)

    def time_moves_points(self) -> bool:
        """True if some control point depends on t* (boundary conditions, free t*)."""
        if not self.free_time:
            return False
        return any(np.any(vm.dense[:, np.isin(vm.cols, [self.i_t, self.i_s])]) for vm in self.maps)

    def movement(self, step: FloatArray) -> FloatArray:
        """Bound per vehicle and axis on how far its curve moves when |dz| <= step, m.

        A point of the curve is a convex combination of control points, so it moves at most
        as far as the farthest control point: max_b sum_l |dP_b,d / dz_l| step_l.
        """
        big_n = self.N
        out = np.zeros((self.n, 3))
        for i, vm in enumerate(self.maps):
            coef = np.abs(vm.dense.reshape(big_n + 1, 3, -1))
            s = step[vm.cols]
            with np.errstate(invalid="ignore"):
                per = np.where(coef > 0.0, coef * s[None, None, :], 0.0).sum(axis=2)
            out[i] = per.max(axis=0)
        return out

    # ------------------------------------------------------------------ values

    def points(self, z: FloatArray) -> FloatArray:
        """Control points (n, N+1, 3), m, at z."""
        z = np.asarray(z, dtype=np.float64)
        return np.stack(
            [(vm.dense @ z[vm.cols] + vm.const).reshape(self.N + 1, 3) for vm in self.maps]
        )

    def t_final(self, z: FloatArray) -> float:
        """t*, s, at z."""
        fixed = self.problem.t_final
        if fixed is not None:
            return float(fixed)
        return float(self.t_ref * z[self.i_t])

    def durations(self, z: FloatArray) -> FloatArray:
        """t_i^*, s, shape (n,)."""
        return self.t_final(z) + np.asarray(self.problem.arrival_offsets)

    def pack(self, points: FloatArray, t_final: float) -> FloatArray:
        """z from control points (n, N+1, 3) and t* (least squares on the free coordinates)."""
        z = np.zeros(self.nz)
        idx = self.position_index
        mask = idx >= 0
        z[idx[mask]] = (
            points[mask] - np.broadcast_to(self.center, points.shape)[mask]
        ) / self.scale
        if self.free_time:
            z[self.i_t] = t_final / self.t_ref
            z[self.i_s] = (t_final / self.t_ref) ** 2
        return z

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """Variable bounds from the geofence (convex hull) and the t* bounds."""
        lbz = np.full(self.nz, -np.inf)
        ubz = np.full(self.nz, np.inf)
        p = self.problem
        idx = self.position_index
        if p.geofence is not None:
            lo, hi = p.geofence
            for d in range(3):
                sel = idx[:, :, d][idx[:, :, d] >= 0]
                lbz[sel] = (lo[d] - self.center[d]) / self.scale
                ubz[sel] = (hi[d] - self.center[d]) / self.scale
        if self.free_time:
            t_lo, t_hi = p.t_final_bounds
            lbz[self.i_t], ubz[self.i_t] = t_lo / self.t_ref, t_hi / self.t_ref
            lbz[self.i_s], ubz[self.i_s] = (t_lo / self.t_ref) ** 2, (t_hi / self.t_ref) ** 2
        return lbz, ubz

    # ------------------------------------------------------------------ blocks

    def _curve(self, i: int, mat: FloatArray) -> tuple[sp.csr_matrix, FloatArray]:
        """Y = (mat kron I3) P_i as (ymap, y0): mat (M+1, N+1)."""
        import scipy.sparse as sp

        vm = self.maps[i]
        nloc = vm.cols.size
        const = (mat @ vm.const.reshape(self.N + 1, 3)).reshape(-1)
        if nloc == 0:  # a curve fixed by its boundary conditions: Y is a constant
            return sp.csr_matrix((const.size, self.nz)), const
        dense = (mat @ vm.dense.reshape(self.N + 1, 3 * nloc)).reshape(-1, nloc)
        coo = sp.coo_matrix(dense)
        ymap = sp.csr_matrix(
            (coo.data, (coo.row, vm.cols[coo.col])), shape=(dense.shape[0], self.nz)
        )
        return ymap, const

    def held_matrix(self) -> FloatArray:
        """(N+1, N+1) matrix whose rows all pick P_N: a vehicle held at its goal."""
        held = np.zeros((self.N + 1, self.N + 1))
        held[:, self.N] = 1.0
        return held

    def trust_ball_batch(self, z_center: FloatArray, radius_m: float) -> SquaredNormBatch | None:
        r"""Rows :math:`\|P_{i,a}(z) - P_{i,a}(z_c)\|^2 \le r^2` for every control point that moves.

        The Euclidean trust region of a round: every point of every curve, a convex
        combination of its control points, then moves at most r (m), and a pair's distance at
        most 2 r, against 2 sqrt(d) r for the box |dz| <= r of the same radius (d free axes).
        """
        import scipy.sparse as sp

        big_n = self.N
        keys: list[tuple] = []
        vals, rows, cols, y0 = [], [], [], []
        for i, vm in enumerate(self.maps):
            if vm.cols.size == 0:
                continue
            dense = vm.dense.reshape(big_n + 1, 3, -1)
            moving = np.flatnonzero(np.any(dense != 0.0, axis=(1, 2)))
            for a in map(int, moving):
                base = len(keys) * 3
                rr, cc = np.nonzero(dense[a])
                vals.append(dense[a][rr, cc])
                rows.append(base + rr)
                cols.append(vm.cols[cc])
                y0.append(-(dense[a] @ z_center[vm.cols]))
                keys.append(("trust", i, a))
        if not keys:
            return None
        ymap = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(3 * len(keys), self.nz),
        )
        return SquaredNormBatch(
            tuple(keys),
            ymap,
            np.concatenate(y0),
            0,
            3,
            np.full(len(keys), radius_m**-2),
            -np.inf,
            1.0,
        )

    def pair_batch(
        self,
        keys: list[tuple],
        i: NDArray[np.int64],
        j: NDArray[np.int64],
        mat_i: FloatArray,
        mat_j: FloatArray,
        clearance: float,
    ) -> SquaredNormBatch:
        """Clearance (3) blocks at once: Y_b = mat_i[b] P_i[b] - mat_j[b] P_j[b].

        mat_i, mat_j : (B, N+1, N+1) restriction matrices (or :meth:`held_matrix`).
        """
        import scipy.sparse as sp

        big_n, width = self.N, self._width
        b = len(keys)
        rows_per = (big_n + 1) * 3
        ymap_parts, y0 = [], np.zeros((b, big_n + 1, 3))
        base = (np.arange(b) * rows_per)[:, None, None, None] + (
            np.arange(big_n + 1)[None, :, None, None] * 3 + np.arange(3)[None, None, :, None]
        )
        for sign, v, mat in ((1.0, i, mat_i), (-1.0, j, mat_j)):
            dense = np.einsum("bak,bkm->bam", mat, self._dense[v]).reshape(b, big_n + 1, 3, width)
            cols = np.broadcast_to(self._cols[v][:, None, None, :], dense.shape)
            keep = (cols >= 0) & (dense != 0.0)
            rows = np.broadcast_to(base, dense.shape)
            ymap_parts.append((sign * dense[keep], rows[keep], cols[keep]))
            y0 += sign * np.einsum("bak,bkd->bad", mat, self._const[v])
        vals = np.concatenate([p[0] for p in ymap_parts])
        rows = np.concatenate([p[1] for p in ymap_parts])
        cols = np.concatenate([p[2] for p in ymap_parts])
        ymap = sp.csr_matrix((vals, (rows, cols)), shape=(b * rows_per, self.nz))
        return SquaredNormBatch(
            tuple(keys), ymap, y0.reshape(-1), big_n, 3, np.full(b, 1.0 / clearance**2), 1.0, np.inf
        )

    def speed_blocks(
        self, key: tuple, i: int, piece: tuple[float, float], v_lo: float, v_hi: float
    ) -> list[SquaredNormBlock]:
        """Speed (1a) on [tau0, tau1] of vehicle i: one two-sided block (fixed t*) or two."""
        big_n = self.N
        mat = restriction(big_n - 1, *piece) @ bz.derivative_matrix(big_n)
        ymap, y0 = self._curve(i, mat)
        if not self.free_time:
            t_i = float(self.problem.t_final + self.problem.arrival_offsets[i])
            lo = (v_lo / v_hi) ** 2 if v_lo > 0.0 else -np.inf
            return [SquaredNormBlock(key, ymap, y0, big_n - 1, 3, 1.0 / (v_hi * t_i) ** 2, lo, 1.0)]
        out = [
            SquaredNormBlock(
                (*key, "max"),
                ymap,
                y0,
                big_n - 1,
                3,
                1.0 / (v_hi * self.t_ref) ** 2,
                -np.inf,
                0.0,
                TimeTerm(self.i_t, 1.0, 0.0, -1.0),
            )
        ]
        if v_lo > 0.0:
            out.append(
                SquaredNormBlock(
                    (*key, "min"),
                    ymap,
                    y0,
                    big_n - 1,
                    3,
                    1.0 / (v_lo * self.t_ref) ** 2,
                    0.0,
                    np.inf,
                    TimeTerm(self.i_t, 1.0, 0.0, -1.0),
                )
            )
        return out

    def accel_block(
        self, key: tuple, i: int, piece: tuple[float, float], a_hi: float
    ) -> SquaredNormBlock:
        """Acceleration (1b) on [tau0, tau1] of vehicle i."""
        big_n = self.N
        mat = restriction(big_n - 2, *piece) @ _derivative2(big_n)
        ymap, y0 = self._curve(i, mat)
        if not self.free_time:
            t_i = float(self.problem.t_final + self.problem.arrival_offsets[i])
            return SquaredNormBlock(
                key, ymap, y0, big_n - 2, 3, 1.0 / (a_hi * t_i**2) ** 2, -np.inf, 1.0
            )
        return SquaredNormBlock(
            key,
            ymap,
            y0,
            big_n - 2,
            3,
            1.0 / (a_hi * self.t_ref**2) ** 2,
            -np.inf,
            0.0,
            TimeTerm(self.i_s, 1.0, 0.0, -1.0),
        )

    def time_definition_block(self) -> LinearBlock:
        """z_S - z_T^2 = 0 (S = t*^2)."""
        import scipy.sparse as sp

        a = sp.csr_matrix(([1.0], ([0], [self.i_s])), shape=(1, self.nz))
        return LinearBlock(
            ("time",), a, np.zeros(1), np.zeros(1), np.zeros(1), TimeTerm(self.i_t, 1.0, 0.0, -1.0)
        )

    def obstacle_block(
        self,
        key: tuple,
        i: int,
        piece: tuple[float, float],
        condition: KeepOut,
        mat: FloatArray | None = None,
    ) -> SquaredNormBlock | LinearBlock:
        r"""One keep-out condition (:meth:`obstacle_condition`) on a piece of vehicle i.

        A :class:`~fleetsync.geometry.obstacles.BallKeepOut` becomes the squared-norm rows
        :math:`\|F (P_a - c)\|^2 / \rho^2 \ge 1` (of the coordinates F selects, or of F
        applied to the control points), a
        :class:`~fleetsync.geometry.obstacles.HalfSpaceKeepOut` the linear rows
        :math:`n \cdot P_a \ge b` (of that coordinate alone for a face). The control points
        are :math:`R(\tau_0, \tau_1) P_i`, or ``mat`` :math:`P_i` when it is given (M+1, N+1):
        the stop after arrival, :math:`R_5(s_0, s_1) S_k P_i`, degree M = 5.
        """
        import scipy.sparse as sp

        if mat is None:
            mat = restriction(self.N, *piece)
        degree = mat.shape[0] - 1
        ymap, y0 = self._curve(i, mat)
        if isinstance(condition, BallKeepOut):
            return self._ball_block(key, ymap, y0, condition, degree)
        if condition.axis is None:
            # n . P_a >= b for every control point
            pick = sp.kron(sp.eye(degree + 1), condition.normal[None, :], format="csr")
            return LinearBlock(
                key,
                sp.csr_matrix(pick @ ymap),
                pick @ y0,
                np.full(degree + 1, condition.bound),
                np.full(degree + 1, np.inf),
            )
        # a face: sign * P_a[axis] >= b for every control point
        axis = condition.axis
        sign = float(condition.normal[axis])
        rows = np.arange(degree + 1) * 3 + axis
        return LinearBlock(
            key,
            sign * ymap[rows],
            sign * y0[rows],
            np.full(degree + 1, condition.bound),
            np.full(degree + 1, np.inf),
        )

    def _ball_block(
        self,
        key: tuple,
        ymap: sp.csr_matrix,
        y0: FloatArray,
        condition: BallKeepOut,
        degree: int,
    ) -> SquaredNormBlock:
        import scipy.sparse as sp

        big_n = degree
        scale = 1.0 / condition.radius**2
        axes = condition.axes
        if axes == (0, 1, 2):
            centred = y0 - np.tile(condition.center, big_n + 1)
            return SquaredNormBlock(key, ymap, centred, big_n, 3, scale, 1.0, np.inf)
        if axes is not None:
            rows = np.arange(big_n + 1)[:, None] * 3 + np.array(axes)[None, :]
            rows = rows.ravel()
            centred = y0[rows] - np.tile(condition.center[list(axes)], big_n + 1)
            return SquaredNormBlock(key, ymap[rows], centred, big_n, len(axes), scale, 1.0, np.inf)
        frame = sp.kron(sp.eye(big_n + 1), condition.frame, format="csr")
        centred = frame @ (y0 - np.tile(condition.center, big_n + 1))
        dim = condition.frame.shape[0]
        return SquaredNormBlock(
            key, sp.csr_matrix(frame @ ymap), centred, big_n, dim, scale, 1.0, np.inf
        )

    @staticmethod
    def obstacle_condition(
        obstacle: Obstacle, piece_points: FloatArray, clearance: float
    ) -> KeepOut:
        """The sufficient condition with the largest margin for these control points (N+1, 3).

        The obstacle offers its candidates (``Obstacle.keep_out``: for a box its faces and
        the plane facing the nearest control point, for a cylinder also its side); the first
        of those with the largest margin is kept.
        """
        return max(obstacle.keep_out(piece_points, clearance), key=lambda c: c.margin)

    def geofence_blocks(self) -> list[LinearBlock]:
        """lo <= P <= hi for control points that move with a free t* (boundary conditions)."""
        import scipy.sparse as sp

        p = self.problem
        if p.geofence is None or not self.free_time:
            return []
        out = []
        lo, hi = p.geofence
        for i, vm in enumerate(self.maps):
            dense = vm.dense.reshape(self.N + 1, 3, -1)
            time_q = [q for q, c in enumerate(vm.cols) if c in (self.i_t, self.i_s)]
            for b in range(self.N + 1):
                if self.position_index[i, b, 0] >= 0 or not np.any(dense[b][:, time_q]):
                    continue
                coo = sp.coo_matrix(dense[b])
                a = sp.csr_matrix((coo.data, (coo.row, vm.cols[coo.col])), shape=(3, self.nz))
                out.append(LinearBlock(("geofence", i, b), a, vm.const.reshape(-1, 3)[b], lo, hi))
        return out

    def stop_fence_block(self, i: int, ratio: float, inset_m: float = 0.0) -> LinearBlock | None:
        r"""lo + d <= b_a <= hi - d for the stop's control points b_1..b_5 = S_k P_i (geofence).

        S_k is :func:`fleetsync.geometry.braking.stop_matrix` at the stop ratio k = T_i / t_i*
        (the stop after arrival, linear in the path's control points for a fixed k; b_0 is
        the goal). By the convex hull property the whole stop then stays in the box. None
        without a geofence or when the stop does not depend on z; pinned axes get no rows
        (every control point sits on the pinned value there). ``inset_m`` = d (m) shrinks the
        box: the rows hold to IPOPT's tolerance and k to the solve's, the certificate exactly.
        """
        import scipy.sparse as sp

        p = self.problem
        if p.geofence is None:
            return None
        ymap, y0 = self._curve(i, stop_matrix(self.N, ratio)[1:])
        free = np.flatnonzero(~self.pinned)
        rows = (np.arange(5)[:, None] * 3 + free[None, :]).ravel()
        a = sp.csr_matrix(ymap[rows])
        if a.nnz == 0:
            return None
        lo, hi = p.geofence[0][free] + inset_m, p.geofence[1][free] - inset_m
        return LinearBlock(("stop_geofence", i), a, y0[rows], np.tile(lo, 5), np.tile(hi, 5))

    # ------------------------------------------------------------------ objective

    def energy_map(self) -> tuple[sp.csr_matrix, FloatArray]:
        r"""F = B z + b0 with :math:`\sum_{rows\ of\ i} F^2 = \sum_d P_{i,d}^\top D_2^\top G D_2 P_{i,d}`."""
        import scipy.sparse as sp

        big_n = self.N
        g = gram_matrix(big_n - 2)
        u = np.linalg.cholesky(g).T  # G = U^T U
        k = u @ _derivative2(big_n)  # (N-1, N+1)
        mats, consts = [], []
        for i in range(self.n):
            ymap, y0 = self._curve(i, k)
            mats.append(ymap)
            consts.append(y0)
        return sp.vstack(mats, format="csr"), np.concatenate(consts)

    def objective(
        self, z_sym: CasadiExpr, energy_ref: float, kind: str | None = None
    ) -> CasadiExpr:
        """f(z) as a CasADi MX expression, normalised by ``energy_ref`` (m^2/s^3).

        ``kind`` overrides the problem's objective ("energy", "time", "weighted").
        """
        import casadi as ca

        from fleetsync.planner.constraints import _dm

        p = self.problem
        kind = p.objective if kind is None else kind
        b, b0 = self.energy_map()
        f_rows = ca.mtimes(_dm(b), z_sym) + b0
        rows_per = 3 * (self.N - 1)
        if not self.free_time:
            w = np.repeat(1.0 / self.durations(np.zeros(self.nz)) ** 3, rows_per)
            return ca.dot(w, f_rows * f_rows) / energy_ref
        t = self.t_ref * z_sym[self.i_t]
        energy = ca.sumsqr(f_rows) / t**3
        if kind == "energy":
            return energy / energy_ref
        if kind == "time":
            # t* with a small energy term so that the minimiser is unique
            return t / self.t_ref + 1e-3 * energy / energy_ref
        return (energy + p.time_weight * t) / energy_ref

    def energy_value(self, points: FloatArray, durations: FloatArray) -> float:
        r""":math:`\sum_i \int_0^{t_i^*} \|x_i''\|^2 dt` of control points (n, N+1, 3), m^2/s^3."""
        big_n = self.N
        h = _derivative2(big_n).T @ gram_matrix(big_n - 2) @ _derivative2(big_n)
        per = np.einsum("nad,ab,nbd->n", points, h, points)
        return float(np.sum(per / np.asarray(durations) ** 3))
