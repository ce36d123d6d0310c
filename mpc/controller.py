"""Controllers: one ``step(x, t) -> u`` interface for MPC, LQR and iLQR."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from nmpc.ocp.validate import finite_vector, integer, positive, real

from .trace import _aligned


class StepInfo:
    """What the last 'step' did: the solver's status and outcome (see
    transcription.solvers.OUTCOMES), iterations and time, and the predicted plan.

    'mode' is 'nominal' (the problem as stated) or 'recovery' (its soft twin, solved while
    the measured state violates a hard state constraint); 'capped' says the solve stopped at
    its iteration or time cap and its iterate was applied (a real-time iteration);
    'fallback' that the control came from the previous plan (or the control guess), not
    from this step's solve; 'deadline_missed' that the solve took longer than the control
    period.

    'plan' is (times, states (N+1, nx), controls (N, nu)), or a function returning it that
    is called once, when a plan field is first read; with a solver 'result', the status,
    outcome, iterations and cost are read from it when first asked for. A step computes nothing
    that nobody reads.
    """

    __slots__ = ("success", "fallback", "solve_time", "plan", "result", "extra")
    __slots__ += ("mode", "capped", "deadline_missed")
    __slots__ += ("_status", "_outcome", "_iterations", "_cost")

    def __init__(
        self,
        success: bool = True,
        fallback: bool = False,
        status: str = "",
        outcome: str = "",
        iterations: int = 0,
        solve_time: float = 0.0,
        cost: float = float("nan"),
        plan: tuple | Callable[[], tuple] | None = None,
        extra: dict | None = None,
        result=None,
        mode: str = "nominal",
        capped: bool = False,
        deadline_missed: bool = False,
    ) -> None:
        self.success, self.fallback, self.solve_time, self.cost = (
            success,
            fallback,
            solve_time,
            cost,
        )
        self._status, self._outcome, self._iterations = status, outcome, iterations
        self.plan, self.result = plan, result
        self.extra = {} if extra is None else extra
        self.mode, self.capped, self.deadline_missed = mode, capped, deadline_missed

    def __repr__(self) -> str:
        if not self.recorded:
            return "StepInfo (no step yet)"
        status = f"{self.status}, outcome {self.outcome or '-'}"
        return "StepInfo\n" + _aligned(
            [
                ("status", status + ("" if self._flag() == "success" else f"; {self._flag()}")),
                ("iterations", str(self.iterations)),
                ("solve time", f"{1e3 * self.solve_time:.3g} ms"),
                ("cost", f"{self.cost:.6g}"),
                ("plan", "none" if self.plan is None else "kept (read on demand)"),
            ]
        )

    def _flag(self) -> str:
        flags = [] if self.mode == "nominal" else [self.mode]
        flags += ["capped"] if self.capped else []
        flags += ["deadline missed"] if self.deadline_missed else []
        if not self.success and not self.capped:
            flags.insert(0, "FAILED, fallback applied" if self.fallback else "FAILED")
        return ", ".join(flags) or "success"

    @property
    def recorded(self) -> bool:
        """Whether a step has filled this record (a fresh StepInfo has no status)."""
        return bool(self.status) or self.result is not None

    def brief(self) -> str:
        """One line: status, iterations and solve time."""
        plural = "" if self.iterations == 1 else "s"
        return (
            f"{self.status} ({self._flag()}), {self.iterations} iteration{plural}, "
            f"{1e3 * self.solve_time:.3g} ms"
        )

    @property
    def status(self) -> str:
        """The solver's own status."""
        return self._status if self.result is None else self.result.status

    @status.setter
    def status(self, value: str) -> None:
        self._status, self.result = value, None

    @property
    def cost(self) -> float:
        """The objective of the solve."""
        return self._cost if self.result is None else self.result.f

    @cost.setter
    def cost(self, value: float) -> None:
        self._cost = value

    @property
    def message(self) -> str:
        """The solver's whole message (its error text when it raised; '' without a result)."""
        return "" if self.result is None else self.result.message

    @property
    def outcome(self) -> str:
        """The outcome, the same for every solver."""
        return self._outcome if self.result is None else self.result.outcome

    @property
    def iterations(self) -> int:
        """The solver's iterations."""
        return self._iterations if self.result is None else self.result.iterations

    def _plan(self, i: int) -> np.ndarray | None:
        if callable(self.plan):
            self.plan = self.plan()
        return None if self.plan is None else self.plan[i]

    @property
    def plan_t(self) -> np.ndarray | None:
        """Times of the plan's nodes."""
        return self._plan(0)

    @property
    def plan_x(self) -> np.ndarray | None:
        """Planned states (N+1, nx)."""
        return self._plan(1)

    @property
    def plan_u(self) -> np.ndarray | None:
        """Planned controls (N, nu)."""
        return self._plan(2)


class Controller(ABC):
    """Maps a measured state (and time) to the control to apply now."""

    nx: int
    nu: int
    dt: float
    last: StepInfo
    #: whether the controller's warm start assumes one interval dt per step
    shifts_by_interval: bool = False

    @abstractmethod
    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The control to apply at time ``t`` in measured state ``x``."""

    def __repr__(self) -> str:
        rows = [
            *self._repr_rows(),
            ("sizes", f"nx = {self.nx}, nu = {self.nu}; control period {self.dt:.4g} s"),
        ]
        last = getattr(self, "last", None)
        if last is not None and last.recorded:
            rows.append(("last step", last.brief()))
        name = getattr(getattr(self, "prob", None), "name", None)
        return f"{type(self).__name__}" + (f" of {name!r}" if name else "") + "\n" + _aligned(rows)

    def _repr_rows(self) -> list[tuple[str, str]]:
        """(label, text) rows that say what the controller is (for the repr)."""
        return []

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless controllers keep it
        """Forget warm starts and history (default: nothing to forget)."""

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Constraint margins (negative where violated) at (x, u, t); none by default."""
        return np.zeros(0)

    def acting(self, u: np.ndarray, t: float, dt: float) -> np.ndarray:
        """The command acting on the plant over [t, t + dt) once 'u' is sent at t (what an
        estimator's model is driven by): 'u' itself unless the controller compensates a delay."""
        return u


class Feedback(Controller):
    """A state-feedback policy u = policy(x, t) as a controller (for example an HJB policy)."""

    def __init__(self, policy, nx: int, nu: int, dt: float) -> None:
        if not callable(policy):
            raise TypeError(f"policy must be a function of (x, t), got {policy!r}")
        self.policy, self.dt = policy, positive(dt, "dt")
        self.nx, self.nu = integer(nx, "nx", minimum=1), integer(nu, "nu", minimum=1)
        self.last = StepInfo()

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        x, t = finite_vector(x, "measured state", self.nx), real(t, "t")
        u = np.asarray(self.policy(x, t), float).ravel()
        if u.size != self.nu:
            raise ValueError(f"the policy returned {u.size} controls, expected {self.nu}")
        return u
