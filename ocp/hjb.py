"""Semi-Lagrangian solver of the Hamilton-Jacobi-Bellman equation on 1- to 3-D grids.

The HJB equation ``dV/dt + min_u [L(x, u) + dV/dx f(x, u)] = 0`` is discretised by applying
Bellman's principle over one time step ``dt`` at every node ``x_i`` of a rectangular grid:

    V(x_i) = min_u [ l_dt(x_i, u) + V(y(x_i, u)) ]

where ``y`` is the foot of the characteristic and ``V(y)`` is the multilinear interpolant
of the nodal values. ``scheme="euler"`` uses ``y = x + dt f(x, u)`` and
``l_dt = dt L(x, u)``; ``scheme="rk2"`` (default) uses Heun's foot
``y = x + dt/2 [f(x, u) + f(x + dt f(x, u), u)]`` and the trapezoidal cost
``l_dt = dt/2 [L(x, u) + L(y, u)]``. ``u`` ranges over a finite set of candidate controls
(see ``control_box`` for a sampled box); ties pick the first candidate. A single control
sampled uniformly is treated as the interval it samples: an interior minimum is refined by
the parabola through its two neighbours (which removes the error of sampling u, about
r (du / 2)^2 per unit time for a quadratic cost r u^2).

Boundary: feet outside the grid are clamped (projected) onto the box, i.e. the value is
extrapolated constantly across the boundary. The interpolation weights stay convex, so the
scheme is monotone and stable, but values near the boundary are only meaningful where the
optimal trajectories stay inside: choose the box larger than the region of interest.

Dynamics and costs are time-invariant, given either as vectorised numpy callables
(``f(x, u)`` with ``x`` of shape ``(M, n)``, ``u`` of shape ``(m,)``, returning ``(M, n)``)
or as CasADi Functions of column vectors, evaluated on all nodes at once with ``.map``.
Since the feet do not change between iterations, the interpolation is assembled once into
a sparse matrix and each Bellman update is a sparse product followed by a minimum.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike

Dynamics = Callable[[np.ndarray, np.ndarray], np.ndarray] | ca.Function
RunningCost = Callable[[np.ndarray, np.ndarray], np.ndarray] | ca.Function
StateFunction = Callable[[np.ndarray], np.ndarray] | ca.Function
Scheme = Literal["euler", "rk2"]


def control_box(lower: ArrayLike, upper: ArrayLike, num: int | Sequence[int]) -> np.ndarray:
    """Candidate controls sampling the box ``lower <= u <= upper``: shape ``(p, m)``.

    ``num`` samples per control axis (equally spaced, end points included), tensor grid.
    """
    lower, upper = np.atleast_1d(lower).astype(float), np.atleast_1d(upper).astype(float)
    num = np.broadcast_to(num, lower.shape)
    if lower.shape != upper.shape or lower.ndim != 1 or np.any(lower > upper):
        raise ValueError(f"need 1-D bounds with lower <= upper, got {lower} and {upper}")
    axes = [np.linspace(lo, up, k) for lo, up, k in zip(lower, upper, num, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lower.size)


def _check_grid(grid: Sequence[ArrayLike]) -> tuple[np.ndarray, ...]:
    axes = tuple(np.asarray(g, dtype=float) for g in grid)
    for d, g in enumerate(axes):
        if g.ndim != 1 or g.size < 2 or not np.all(np.isfinite(g)) or np.any(np.diff(g) <= 0):
            raise ValueError(
                f"grid axis {d} must be a finite, strictly increasing 1-D array with at least "
                f"2 points; pass the grid as a list of axes, e.g. [np.linspace(-1, 1, 101)]"
            )
    if not 1 <= len(axes) <= 3:
        raise ValueError(
            f"the HJB grid must have 1 to 3 axes (the node count grows like N^n), got {len(axes)}"
        )
    return axes


def _check_controls(controls: ArrayLike) -> np.ndarray:
    u = np.asarray(controls, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    if u.ndim != 2 or u.shape[0] == 0 or not np.all(np.isfinite(u)):
        raise ValueError(
            f"controls must be a finite array of shape (p,) or (p, m), p >= 1, got {u.shape}"
        )
    return u


def _vectorised(fun: Callable | ca.Function, name: str, dims: tuple[int, ...]) -> Callable:
    """``fun`` as a numpy callable of points ``(M, dims[0])`` and, if any, a control."""
    if isinstance(fun, ca.Function):
        sizes = tuple(fun.numel_in(i) for i in range(fun.n_in()))
        if sizes != dims or fun.n_out() != 1:
            raise ValueError(
                f"{name}: CasADi Function must take inputs of sizes {dims} and return one "
                f"output, got inputs {sizes} and {fun.n_out()} outputs"
            )

        def call(x: np.ndarray, *u: np.ndarray) -> np.ndarray:
            cols = [np.tile(np.reshape(v, (-1, 1)), (1, x.shape[0])) for v in u]
            return np.asarray(fun.map(x.shape[0])(x.T, *cols)).T

        return call
    if not callable(fun):
        raise TypeError(f"{name} must be a callable or a casadi.Function, got {type(fun).__name__}")
    return fun


def _evaluate(fun: Callable, name: str, shape: tuple[int, ...], *args: np.ndarray) -> np.ndarray:
    """Call ``fun`` and check its result has ``shape``; scalar results may be ``(M, 1)``."""
    out = np.asarray(fun(*args), dtype=float)
    if len(shape) == 1 and out.shape in ((), (1,), (shape[0], 1), (1, shape[0])):
        out = np.broadcast_to(out.reshape(-1), shape)
    if out.shape != shape:
        raise ValueError(
            f"{name} returned shape {out.shape} for {shape[0]} points, expected {shape}"
        )
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} returned non-finite values")
    return out


def _corners(grid: tuple[np.ndarray, ...], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat node indices and weights ``(M, 2^n)`` of the multilinear interpolant at ``x``.

    Points are clamped to the box first, so all weights are in [0, 1] and sum to 1.
    """
    shape = tuple(g.size for g in grid)
    idx = np.zeros((x.shape[0], 1), dtype=np.intp)
    w = np.ones((x.shape[0], 1))
    for d, g in enumerate(grid):
        p = np.clip(x[:, d], g[0], g[-1])
        i = np.clip(np.searchsorted(g, p, side="right") - 1, 0, g.size - 2)
        t = (p - g[i]) / (g[i + 1] - g[i])
        stride = int(np.prod(shape[d + 1 :]))
        idx = np.concatenate([idx + i[:, None] * stride, idx + (i[:, None] + 1) * stride], 1)
        w = np.concatenate([w * (1 - t)[:, None], w * t[:, None]], 1)
    return idx, w


def _uniform_axis(controls: np.ndarray) -> float | None:
    """The spacing of a single control axis sampled uniformly in increasing order (at least
    3 values), else None: where the minimum over u may be refined between samples."""
    if controls.shape[1] != 1 or controls.shape[0] < 3:
        return None
    d = np.diff(controls[:, 0])
    return float(d[0]) if d[0] > 0 and np.allclose(d, d[0], rtol=1e-9, atol=0) else None


def _minimum(Q: np.ndarray, du: float | None) -> tuple[np.ndarray, np.ndarray]:
    """min over the candidates (rows) of Q for each node (column), and the minimising
    offset in samples. With a uniform control axis (spacing ``du``) an interior minimum
    Q_j is refined by the parabola through Q_j-1, Q_j, Q_j+1: its vertex lies
    (Q_j-1 - Q_j+1) / (2 c) samples from u_j and drops Q_j by (Q_j+1 - Q_j-1)^2 / (8 c),
    c = Q_j+1 - 2 Q_j + Q_j-1 > 0 (the control set is then the interval, not the samples)."""
    best = np.argmin(Q, axis=0)
    cols = np.arange(Q.shape[1])
    value = Q[best, cols]
    if du is None:
        return value, best.astype(float)
    j = np.clip(best, 1, Q.shape[0] - 2)
    qm, q0, qp = Q[j - 1, cols], Q[j, cols], Q[j + 1, cols]
    c = qp - 2 * q0 + qm
    inner = (best == j) & (c > 0) & np.isfinite(c)
    c = np.where(inner, c, 1.0)
    shift = np.where(inner, (qm - qp) / (2 * c), 0.0)
    drop = np.where(inner, (qp - qm) ** 2 / (8 * c), 0.0)
    return value - drop, best + shift


def _interpolate(grid: tuple[np.ndarray, ...], values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Multilinear interpolant of the flat nodal ``values`` at points ``x`` ``(M, n)``."""
    idx, w = _corners(grid, x)
    return np.where(w > 0, w * values[idx], 0.0).sum(axis=1)  # w = 0 masks V = inf


@dataclass(frozen=True, eq=False)
class _Step:
    """One semi-Lagrangian step: feet ``y(x, u_j)`` and costs ``l_dt(x, u_j)``."""

    f: Callable
    L: Callable
    controls: np.ndarray
    dt: float
    scheme: Scheme

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feet ``(p, M, n)`` and step costs ``(p, M)`` for points ``x`` ``(M, n)``."""
        M, dt = x.shape[0], self.dt
        feet, costs = [], []
        for u in self.controls:
            k1 = _evaluate(self.f, "dynamics", x.shape, x, u)
            if self.scheme == "euler":
                y = x + dt * k1
                cost = dt * _evaluate(self.L, "running_cost", (M,), x, u)
            else:
                k2 = _evaluate(self.f, "dynamics", x.shape, x + dt * k1, u)
                y = x + 0.5 * dt * (k1 + k2)
                L0 = _evaluate(self.L, "running_cost", (M,), x, u)
                cost = 0.5 * dt * (L0 + _evaluate(self.L, "running_cost", (M,), y, u))
            feet.append(y)
            costs.append(cost)
        return np.stack(feet), np.stack(costs)


@dataclass(frozen=True, eq=False)
class HJBSolution:
    """Value function on the grid with its interpolant and the greedy feedback.

    ``values`` is ``V(., 0)`` on the grid (shape ``(N_1, ..., N_n)``, ``inf`` where the
    target is not reached within ``max_time``). For fixed-horizon problems ``times`` holds
    ``t_k = k dt`` and ``history[k]`` the nodal ``V(., t_k)``; both are ``None`` for
    stationary (minimum-time) problems. ``iterations`` counts Bellman updates and
    ``converged`` tells whether the fixed-point iteration met its tolerance.
    ``error_estimate`` is |V(x0) - V_2h(x0)| against the grid coarsened by 2, where
    'solve_ocp' computed it.
    """

    grid: tuple[np.ndarray, ...]
    values: np.ndarray
    controls: np.ndarray
    dt: float
    times: np.ndarray | None
    history: np.ndarray | None
    iterations: int
    converged: bool
    _step: _Step = field(repr=False)
    error_estimate: float | None = None

    def _points(self, x: ArrayLike) -> tuple[np.ndarray, tuple[int, ...]]:
        x = np.asarray(x, dtype=float)
        n = len(self.grid)
        if x.shape[-1:] != (n,):
            raise ValueError(f"states must have shape (..., {n}), got {x.shape}")
        return x.reshape(-1, n), x.shape[:-1]

    def _nodal(self, t: float) -> np.ndarray:
        """Flat nodal values at time ``t`` (linear in time between steps, clipped to [0, T])."""
        if self.history is None:
            return self.values.reshape(-1)
        K = self.history.shape[0] - 1
        s = np.clip(t, 0.0, self.times[-1]) / self.dt
        k = min(int(s), K - 1)
        return ((1 - (s - k)) * self.history[k] + (s - k) * self.history[k + 1]).reshape(-1)

    def value(self, x: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Interpolated ``V(x, t)`` for states ``x`` of shape ``(..., n)``; returns ``(...)``.

        States outside the box are clamped onto it; ``t`` is ignored for stationary problems.
        """
        pts, batch = self._points(x)
        return _interpolate(self.grid, self._nodal(t), pts).reshape(batch)

    def policy(self, x: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Feedback ``u(x, t) = argmin_u [ l_dt(x, u) + V(y(x, u), t + dt) ]``: ``(..., m)``.

        The same one-step expression as the solver, evaluated at arbitrary states (first
        candidate on ties). Inside a minimum-time target the choice is arbitrary.
        """
        pts, batch = self._points(x)
        feet, costs = self._step(pts)
        p, M, n = feet.shape
        V_next = _interpolate(self.grid, self._nodal(t + self.dt), feet.reshape(-1, n))
        du = _uniform_axis(self.controls)
        _, best = _minimum(costs + V_next.reshape(p, M), du)
        if du is None:
            return self.controls[best.astype(int)].reshape(*batch, -1)
        return (self.controls[0, 0] + du * best).reshape(*batch, 1)

    def plot(self, path: str | None = None, title: str | None = None):
        """The value function V(x, 0) and the policy's first control u(x, 0) on the grid (for
        3 states, on the middle slice of the last axis); saved to ``path`` if given."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        n = len(self.grid)
        axes2 = self.grid[:2]
        if n == 1:
            pts = self.grid[0][:, None]
        else:
            mesh = np.meshgrid(*axes2, indexing="ij")
            cols = [m.ravel() for m in mesh]
            if n == 3:
                cols.append(np.full(cols[0].size, self.grid[2][self.grid[2].size // 2]))
            pts = np.column_stack(cols)
        V = self.value(pts)
        U = self.policy(pts)[:, 0]
        fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
        for ax, data, name in ((axes[0], V, "V(x, 0)"), (axes[1], U, "u*(x, 0)[0]")):
            if n == 1:
                ax.plot(self.grid[0], data)
                ax.set_xlabel("x[0]")
                ax.set_ylabel(name)
            else:
                finite = np.where(np.isfinite(data), data, np.nan).reshape(mesh[0].shape)
                im = ax.pcolormesh(axes2[0], axes2[1], finite.T, shading="auto")
                fig.colorbar(im, ax=ax, label=name)
                ax.set_xlabel("x[0]")
                ax.set_ylabel("x[1]")
            ax.set_title(name + (f" at x[2] = {pts[0, 2]:.3g}" if n == 3 else ""), fontsize=9)
        fig.suptitle(
            title or f"HJB on {'x'.join(str(g.size) for g in self.grid)} nodes, dt {self.dt:g} s",
            fontsize=9,
        )
        if path is not None:
            fig.savefig(path, dpi=110)
            plt.close(fig)
        return fig


def _zero_cost(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.zeros(x.shape[0])


def _unit_cost(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.ones(x.shape[0])


def _setup(
    dynamics: Dynamics,
    grid: Sequence[ArrayLike],
    controls: ArrayLike,
    running_cost: RunningCost,
    dt: float,
    scheme: Scheme,
) -> tuple[tuple[np.ndarray, ...], np.ndarray, _Step, np.ndarray, np.ndarray, sp.csr_matrix]:
    """Validate inputs; return grid, nodes, step, controls, step costs and the sparse
    interpolation matrix ``W`` with ``(W V)[j N + i] = V(y(x_i, u_j))``."""
    axes = _check_grid(grid)
    u = _check_controls(controls)
    n, m = len(axes), u.shape[1]
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    if scheme not in ("euler", "rk2"):
        raise ValueError(f"scheme must be 'euler' or 'rk2', got {scheme!r}")
    f = _vectorised(dynamics, "dynamics", (n, m))
    L = _vectorised(running_cost, "running_cost", (n, m))
    step = _Step(f, L, u, float(dt), scheme)
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, n)
    feet, costs = step(nodes)
    idx, w = _corners(axes, feet.reshape(-1, n))
    N = nodes.shape[0]
    indptr = np.arange(0, idx.size + 1, idx.shape[1])
    W = sp.csr_matrix((w.ravel(), idx.ravel(), indptr), shape=(idx.shape[0], N))
    return axes, nodes, step, u, costs.reshape(-1), W


def solve_finite_horizon(
    dynamics: Dynamics,
    grid: Sequence[ArrayLike],
    controls: ArrayLike,
    *,
    horizon: float,
    dt: float,
    running_cost: RunningCost | None = None,
    terminal_cost: StateFunction | None = None,
    scheme: Scheme = "rk2",
) -> HJBSolution:
    """Fixed-horizon HJB ``dV/dt + min_u [L + dV/dx f] = 0``, ``V(x, T) = E(x)``.

    Backward in time on ``t_k = k dt`` (``dt`` is shrunk so that ``K dt = T``):
    ``V(x_i, t_k) = min_u [ l_dt(x_i, u) + V(y(x_i, u), t_{k+1}) ]``, ``V(., t_K) = E``.
    ``running_cost(x, u)`` and ``terminal_cost(x)`` default to zero.
    """
    if not (horizon > 0 and dt > 0):
        raise ValueError(f"horizon and dt must be positive, got {horizon} and {dt}")
    K = max(1, int(np.ceil(horizon / dt - 1e-9)))
    axes, nodes, step, u, costs, W = _setup(
        dynamics, grid, controls, running_cost or _zero_cost, horizon / K, scheme
    )
    p, N = u.shape[0], nodes.shape[0]
    shape = tuple(g.size for g in axes)
    history = np.empty((K + 1, N))
    if terminal_cost is None:
        history[K] = 0.0
    else:
        E = _vectorised(terminal_cost, "terminal_cost", (len(axes),))
        history[K] = _evaluate(E, "terminal_cost", (N,), nodes)
    du = _uniform_axis(u)
    for k in range(K - 1, -1, -1):
        history[k] = _minimum((costs + W @ history[k + 1]).reshape(p, N), du)[0]
    history = history.reshape(K + 1, *shape)
    return HJBSolution(
        grid=axes,
        values=history[0],
        controls=u,
        dt=step.dt,
        times=step.dt * np.arange(K + 1),
        history=history,
        iterations=K,
        converged=True,
        _step=step,
    )


def solve_min_time(
    dynamics: Dynamics,
    grid: Sequence[ArrayLike],
    controls: ArrayLike,
    *,
    target: StateFunction,
    dt: float,
    max_time: float = 50.0,
    tol: float = 1e-9,
    max_iter: int = 100_000,
    scheme: Scheme = "rk2",
) -> HJBSolution:
    """Minimum time to reach ``target``: ``min_u [1 + dV/dx f] = 0``, ``V = 0`` on target.

    Fixed-point iteration of ``V(x_i) = min(max_time, min_u [ dt + V(y(x_i, u)) ])`` off
    the target nodes (``target(x)`` returns a boolean per state), from ``V = 0``. The
    iterates increase monotonically to the fixed point; the loop stops when the sup-norm
    update is at most ``tol``. Nodes capped at ``max_time`` are reported as ``inf``.
    """
    if not max_time > 0:
        raise ValueError(f"max_time must be positive, got {max_time}")
    axes, nodes, step, u, costs, W = _setup(dynamics, grid, controls, _unit_cost, dt, scheme)
    p, N = u.shape[0], nodes.shape[0]
    inside = _evaluate(_vectorised(target, "target", (len(axes),)), "target", (N,), nodes) > 0
    if not inside.any():
        raise ValueError("the target contains no grid node: enlarge it or refine the grid")
    V = np.zeros(N)
    iterations, converged = 0, False
    du = _uniform_axis(u)
    while not converged and iterations < max_iter:
        V_new = np.minimum(max_time, _minimum((costs + W @ V).reshape(p, N), du)[0])
        V_new[inside] = 0.0
        converged = bool(np.max(np.abs(V_new - V)) <= tol)
        V, iterations = V_new, iterations + 1
    V[V >= max_time] = np.inf
    return HJBSolution(
        grid=axes,
        values=V.reshape(tuple(g.size for g in axes)),
        controls=u,
        dt=step.dt,
        times=None,
        history=None,
        iterations=iterations,
        converged=converged,
        _step=step,
    )


#: default nodes per axis by the number of states (the work grows like nodes^n)
DEFAULT_NODES = {1: 401, 2: 101, 3: 41}


def solve_ocp(
    ocp,
    nodes: int | None = None,
    box: Sequence[tuple[float, float]] | None = None,
    controls: int = 21,
    dt: float | None = None,
    target_radius: float | None = None,
    error_estimate: bool = True,
) -> HJBSolution:
    """The HJB equation of a DSL ``OCP`` with 1 to 3 states and bounded controls.

    A free-final-time OCP whose cost is E = T and whose endpoint fixes the state becomes a
    minimum-time problem with the target |x - x_f|_inf <= ``target_radius`` (default 1.5
    grid spacings per axis, so that the target holds nodes); a fixed-horizon OCP keeps its
    running cost L and terminal cost E. The grid has ``nodes`` per axis (default 401, 101,
    41 for 1, 2, 3 states) over ``box`` (default: the state bounds where finite, else
    3 max(|x0|, 1) about 0) and the control box is sampled with ``controls`` values per
    axis. The time step follows the grid: dt = 2 min_d dx_d / v_d, v_d the largest speed
    |f_d(x0, u)| over the sampled controls (over all nodes without x0), so that the feet
    move about two cells per step where the solution starts. With ``error_estimate`` and a
    fixed x0 the same rules are applied on the grid coarsened by 2 (half the nodes, twice
    dt) and |V(x0) - V_2h(x0)| is stored as 'error_estimate' (for a first-order scheme, an
    estimate of the error of V(x0)). Raises ``ValueError`` naming why an OCP is out of
    reach (too many states, unbounded controls, path constraints).
    """
    from .problem import OCP

    pr = ocp.compile() if isinstance(ocp, OCP) else ocp
    nodes = DEFAULT_NODES.get(pr.nx, 101) if nodes is None else nodes
    if not 1 <= pr.nx <= 3:
        raise ValueError(
            f"HJB on a grid handles 1 to 3 states; {pr.name!r} has {pr.nx} "
            f"({nodes}^{pr.nx} nodes: the curse of dimensionality)"
        )
    if not (np.all(np.isfinite(pr.u_lb)) and np.all(np.isfinite(pr.u_ub))):
        raise ValueError("HJB needs bounded controls to sample the control set")
    if pr.h.numel_out(0):
        raise ValueError("HJB on a grid does not handle path constraints here")
    if not (isinstance(nodes, (int, np.integer)) and nodes >= 3):
        raise ValueError(f"nodes must be an integer of at least 3, got {nodes!r}")
    p = pr.parameter_vector()
    if box is None:
        span = 3 * max(1.0, float(np.max(np.abs(pr.x0)))) if pr.x0 is not None else 3.0
        box = [
            (lo if np.isfinite(lo) else -span, hi if np.isfinite(hi) else span)
            for lo, hi in zip(pr.x_lb, pr.x_ub, strict=True)
        ]
    U = control_box(pr.u_lb, pr.u_ub, controls)
    x, u = ca.SX.sym("x", pr.nx), ca.SX.sym("u", pr.nu)
    r = np.zeros(pr.nr)
    f = ca.Function("f", [x, u], [pr.f(x, u, p, 0.0, r)])

    def one(n: int, dt_scale: float) -> HJBSolution:
        grid = [np.linspace(lo, hi, n) for lo, hi in box]
        dx = np.array([g[1] - g[0] for g in grid])
        step = dt_scale * (_grid_dt(f, grid, dx, U, pr.x0) if dt is None else dt)
        radius = 1.5 * dx if target_radius is None else np.full(pr.nx, float(target_radius))
        return _solve_on_grid(pr, p, f, x, u, r, grid, U, step, radius)

    sol = one(nodes, 1.0)
    if error_estimate and pr.x0 is not None and nodes >= 5:
        coarse = one((nodes - 1) // 2 + 1, 2.0)
        estimate = abs(float(sol.value(pr.x0)) - float(coarse.value(pr.x0)))
        sol = dataclasses.replace(sol, error_estimate=estimate)
    return sol


def _grid_dt(f, grid, dx: np.ndarray, U: np.ndarray, x0) -> float:
    """2 min_d dx_d / v_d, v_d the largest |f_d| over the controls at x0 (else the nodes)."""
    pts = (
        np.asarray(x0, float).reshape(1, -1)
        if x0 is not None
        else np.stack(np.meshgrid(*grid, indexing="ij"), axis=-1).reshape(-1, len(grid))
    )
    fv = _vectorised(f, "dynamics", (len(grid), U.shape[1]))
    speed = np.max([np.max(np.abs(fv(pts, uj)), axis=0) for uj in U], axis=0)
    moving = speed > 0
    if not moving.any():
        return float(2 * np.min(dx))
    return float(2 * np.min(dx[moving] / speed[moving]))


def _solve_on_grid(pr, p, f, x, u, r, grid, U, dt, radius) -> HJBSolution:
    """Minimum time to a fixed state, or the fixed-horizon problem, on one grid."""
    if pr.free_final_time:
        T = ca.SX.sym("T")
        E = pr.E(x, p, T, r)
        if (
            pr.x_final is None
            or np.isnan(pr.x_final).any()
            or not ca.is_equal(ca.simplify(E - T), ca.SX(0))
            or not (pr.L(x, u, p, 0.0, r).is_zero())
        ):
            raise ValueError("HJB handles free final time only as minimum time to a fixed state")
        xf = pr.x_final
        return solve_min_time(
            f,
            grid,
            U,
            dt=dt,
            target=lambda xs: np.all(np.abs(xs - xf) <= radius + 1e-12, axis=-1),
        )
    L = ca.Function("L", [x, u], [pr.L(x, u, p, 0.0, r) + pr.l(x, u, p, 0.0, r) / dt])
    E = ca.Function("E", [x], [pr.E(x, p, float(pr.time), r)])
    if pr.e.numel_out(0):
        raise ValueError(
            "HJB with a fixed horizon handles a terminal cost, not endpoint constraints"
        )
    return solve_finite_horizon(
        f, grid, U, horizon=float(pr.time), dt=dt, running_cost=L, terminal_cost=E
    )
