"""State estimation: the 'Estimator' interface, its registry and the model estimators share.

The estimated state z = [x; d] stacks the OCP's states x and chosen model parameters d
(disturbances: a constant force, a loss, a sensor offset), which become states of a random walk:

    z' = [f(x, u, p(d), t); 0] + w,        y = h(x, p(d)) + v,

with w held over each sampling period, w ~ N(0, diag(q^2)), and v ~ N(0, diag(r^2)); h stacks the
measurements chosen from those the OCP declares ('ocp.measurement'), r their std. An estimator
is fed each measurement y with the command u that acted since the previous one,
'update(y, u, t) -> (z, P)', and returns the estimate and its covariance. Estimators register a
name ('@register("ekf")') and are selected like transcriptions: a name, a spec 'name:k=v,...',
a class or an instance ('get_estimator').
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import bounds, finite_vector, real, vector
from nmpc.transcription.base import parse_spec, registered

ESTIMATORS: dict[str, type[Estimator]] = {}


def register(name: str):
    """Class decorator: make an estimator selectable by name."""
    return registered(ESTIMATORS, "estimator", name)


def get_estimator(estimator, ocp: OCP | CompiledOCP | None = None, **options) -> Estimator:
    """An estimator from a name or spec 'mhe:window=10' (built on 'ocp' with 'options'),
    a class (likewise) or an instance (returned as it is)."""
    if isinstance(estimator, Estimator):
        if options:
            raise TypeError("options apply to an estimator built here, not to an instance")
        return estimator
    if isinstance(estimator, str):
        name, spec = parse_spec(estimator)
        if name not in ESTIMATORS:
            raise ValueError(f"unknown estimator {name!r}; choose from {sorted(ESTIMATORS)}")
        estimator, options = ESTIMATORS[name], {**spec, **options}
    if isinstance(estimator, type) and issubclass(estimator, Estimator):
        if ocp is None:
            raise TypeError(f"building the estimator {estimator.__name__} needs an ocp")
        return estimator(ocp, **options)
    raise TypeError(f"estimator must be a name, an Estimator class or instance, got {estimator!r}")


def _named(values: dict | None, names: list[tuple[str, int]], default: np.ndarray, what: str):
    """'default' with the named blocks replaced by 'values[name]' (a scalar or one value
    per entry)."""
    out, start, known = default.copy(), 0, dict(names)
    unknown = sorted(set(values or {}) - set(known))
    if unknown:
        raise ValueError(f"{what}: unknown names {unknown}; choose from {sorted(known)}")
    for name, n in names:
        if name in (values or {}):
            out[start : start + n] = vector(values[name], f"{what}[{name!r}]", n, broadcast=True)
        start += n
    return out


def _vector(value, n: int, default: np.ndarray, what: str) -> np.ndarray:
    """A scalar broadcast to n entries, n values, or 'default' for None."""
    if value is None:
        return default.copy()
    return vector(value, what, n, broadcast=True)


class EstimationModel:
    """The model an estimator filters with: z = [x; d], z' = f_z(z, u, w, t), y = h_z(z).

    'ocp': an OCP declaring its measurements; 'measure': the names of those measured (default
    all, in the declared order); 'disturbance': names of parameters estimated as states;
    'params': values of the other parameters (default the declared ones); 'process_std': q
    of the states (state derivative units; a scalar or nx values; default 0.1 x the state
    scale); 'disturbance_std': q of the disturbances (default 0.1); 'measurement_std': r by
    measurement name (default the declared std); 'state_bounds', 'disturbance_bounds':
    (lb, ub) pairs (default the OCP's state bounds, none on the disturbances).
    """

    def __init__(
        self,
        ocp: OCP | CompiledOCP,
        measure: Sequence[str] | None = None,
        disturbance: Sequence[str] = (),
        params: dict | None = None,
        process_std=None,
        disturbance_std=None,
        measurement_std: dict | None = None,
        state_bounds: tuple | None = None,
        disturbance_bounds: tuple | None = None,
    ) -> None:
        if not isinstance(ocp, (OCP, CompiledOCP)):
            raise TypeError(f"ocp must be an OCP or a CompiledOCP, got {type(ocp).__name__}")
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        declared = dict(prob.measurement_names)
        if not declared:
            raise ValueError(f"OCP {prob.name!r} declares no measurements: use ocp.measurement")
        measure = list(declared) if measure is None else list(measure)
        disturbance = [disturbance] if isinstance(disturbance, str) else list(disturbance)
        for name, known, what in [(m, declared, "measurement") for m in measure] + [
            (d, dict(prob.parameter_names), "parameter") for d in disturbance
        ]:
            if name not in known:
                raise ValueError(f"unknown {what} {name!r}; the OCP declares {sorted(known)}")
        if not measure or len(set(measure)) != len(measure):
            raise ValueError(f"measure must name distinct measurements, got {measure}")
        self.prob, self.measure, self.disturbance = prob, measure, disturbance
        self.nx, self.nu = prob.nx, prob.nu
        self.params = dict(params or {})
        base = prob.parameter_vector(self.params)
        where = block_slices(prob.parameter_names)
        self._blocks = [where[d] for d in disturbance]
        self.nd = sum(b.stop - b.start for b in self._blocks)
        self.nz = self.nx + self.nd
        self.d0 = np.concatenate([base[b] for b in self._blocks] + [np.zeros(0)])
        z, u, w, t = (
            ca.SX.sym("z", self.nz),
            ca.SX.sym("u", self.nu),
            ca.SX.sym("w", self.nz),
            ca.SX.sym("t"),
        )
        x, p = z[: self.nx], ca.SX(ca.DM(base))
        k = self.nx
        for b in self._blocks:
            n = b.stop - b.start
            p[b] = z[k : k + n]
            k += n
        zdot = ca.vertcat(prob.f(x, u, p, t, ca.DM.zeros(prob.nr)), ca.DM.zeros(self.nd)) + w
        self.f = ca.Function("f_z", [z, u, w, t], [zdot], ["z", "u", "w", "t"], ["zdot"])
        where = block_slices(prob.measurement_names)
        rows = [r for m in measure for r in range(where[m].start, where[m].stop)]
        self.h = ca.Function("h_z", [z], [prob.y(x, p)[rows]], ["z"], ["y"])
        xs = ca.SX.sym("x", self.nx)
        self._output = ca.Function("y", [xs], [prob.y(xs, ca.DM(base))[rows]])
        self.ny = len(rows)
        self.y_names = [(m, declared[m]) for m in measure]
        self.r = _named(measurement_std, self.y_names, prob.y_std[rows], "measurement_std")
        self.q = np.concatenate(
            [
                _vector(process_std, self.nx, 0.1 * prob.x_scale, "process_std"),
                _vector(disturbance_std, self.nd, np.full(self.nd, 0.1), "disturbance_std"),
            ]
        )
        for arr, what in ((self.q, "process and disturbance std"), (self.r, "measurement_std")):
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise ValueError(f"{what} must be positive and finite, got {arr}")
        lo, hi = state_bounds if state_bounds is not None else (prob.x_lb, prob.x_ub)
        dlo, dhi = disturbance_bounds if disturbance_bounds is not None else (-np.inf, np.inf)
        x_lb, x_ub = bounds(lo, hi, "state_bounds", self.nx)
        d_lb, d_ub = bounds(dlo, dhi, "disturbance_bounds", self.nd)
        self.z_lb, self.z_ub = np.concatenate([x_lb, d_lb]), np.concatenate([x_ub, d_ub])
        self.z_scale = np.concatenate([prob.x_scale, np.ones(self.nd)])

    def output(self, x: np.ndarray) -> np.ndarray:
        """y = h(x, p) at a state x of the plant, with the nominal parameters."""
        return np.array(self._output(finite_vector(x, "plant state", self.nx))).ravel()

    def state(self, z: np.ndarray) -> np.ndarray:
        """The OCP's states x of an estimate z."""
        return np.asarray(z, dtype=float)[: self.nx].copy()

    def parameters(self, z: np.ndarray) -> dict[str, np.ndarray]:
        """The estimated disturbances {name: value} of an estimate z."""
        out, k = {}, self.nx
        for name, b in zip(self.disturbance, self._blocks, strict=True):
            n = b.stop - b.start
            out[name] = np.asarray(z, dtype=float)[k : k + n].copy()
            k += n
        return out


def block_slices(names: list[tuple[str, int]]) -> dict[str, slice]:
    """Where each of consecutive (name, size) blocks sits in their stacked vector."""
    out, start = {}, 0
    for name, n in names:
        out[name] = slice(start, start + n)
        start += n
    return out


class Estimator(ABC):
    """Estimates z = [x; d] from the measurements y and the commands u that acted.

    'reset(x0, t0)' sets the prior N(z0, P0) at t0, before any measurement (z0 = [x0; d0],
    P0 = diag(initial_std^2)); 'update(y, u, t)' predicts from the previous time to t with u
    held (u is None at the first update, which only corrects) and corrects with y. The keyword
    options are those of 'EstimationModel'; 'initial_std' is over z (default 0.1 x the state
    scale, 1 for disturbances).
    """

    name: ClassVar[str] = ""

    def __init__(self, ocp: OCP | CompiledOCP, *, initial_std=None, **model_options) -> None:
        self.model = EstimationModel(ocp, **model_options)
        m = self.model
        default = np.concatenate([0.1 * m.prob.x_scale, np.ones(m.nd)])
        self.initial_std = _vector(initial_std, m.nz, default, "initial_std")
        if not np.all(np.isfinite(self.initial_std) & (self.initial_std > 0)):
            raise ValueError(f"initial_std must be positive and finite, got {self.initial_std}")
        self.reset(np.zeros(m.nx))

    @property
    def nz(self) -> int:
        """Size of the estimated state z = [x; d]."""
        return self.model.nz

    def reset(self, x0: np.ndarray, t0: float = 0.0, P0: np.ndarray | None = None, d0=None) -> None:
        """The prior N([x0; d0], P0) at t0 (d0 default: the parameters' values)."""
        m = self.model
        d = m.d0 if d0 is None else _vector(d0, m.nd, m.d0, "d0")
        self.z = np.concatenate([finite_vector(x0, "x0", m.nx), d])
        self.P = np.diag(self.initial_std**2) if P0 is None else np.array(P0, dtype=float)
        if self.P.shape != (m.nz, m.nz):
            raise ValueError(f"P0 must be {m.nz} x {m.nz}, got {self.P.shape}")
        self.t = real(t0, "t0")
        self.updates = 0

    def _inputs(self, y, u, t: float) -> tuple[np.ndarray, np.ndarray | None, float]:
        """Checked (y, u, h): h = t - the previous time, u None when nothing is predicted."""
        m = self.model
        y = finite_vector(y, "measurement y", m.ny)
        h = real(t, "t") - self.t
        if h < -1e-12:
            raise ValueError(f"update at t = {t} is before the previous one at {self.t}")
        if h <= 1e-12:
            if self.updates:
                raise ValueError(f"a second update at t = {t}: give each time one measurement")
            return y, None, 0.0
        if u is None and m.nu:
            raise ValueError(f"update at t = {t} needs the command u that acted since {self.t}")
        u = finite_vector(np.zeros(0) if u is None else u, "command u", m.nu)
        return y, u, h

    @abstractmethod
    def update(self, y: np.ndarray, u: np.ndarray | None, t: float):
        """Fold in the measurement y at time t; return (z, P)."""
