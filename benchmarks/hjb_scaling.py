"""Curse of dimensionality: HJB solve time against grid size in 1, 2 and 3 dimensions.

Each case is the fixed-horizon problem for a chain of n integrators
``x_1' = x_2, ..., x_n' = u`` with cost ``int_0^1 (|x|^2 + u^2) dt + |x(1)|^2``,
``|u| <= 2`` sampled at 17 controls, ``dt = 0.05``, on the box ``[-2, 2]^n`` with ``N``
nodes per axis. ``V(x0, 0)`` at ``x0 = (0.5, ..., 0.5)`` is compared with the LQ value
``x0' P(0) x0`` of the differential Riccati equation (the bound on ``u`` is inactive along
that optimal trajectory, ``|u| <= 1.62``); the error falls with the spacing until the
control sampling dominates. The node count ``N^n``, and with it memory and time, explodes
with n. Run ``python -m nmpc.benchmarks.hjb_scaling``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from nmpc.ocp.hjb import control_box, solve_finite_horizon

CASES = {1: (101, 201, 401, 801, 1601), 2: (21, 41, 81, 161, 321), 3: (11, 21, 31, 41, 51)}


def integrator_chain(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``x_i' = x_{i+1}``, ``x_n' = u``."""
    return np.concatenate([x[:, 1:], np.full((x.shape[0], 1), u[0])], axis=1)


def riccati_value(n: int, x0: np.ndarray) -> float:
    """``x0' P(0) x0`` with ``-P' = A'P + PA - P B B'P + I``, ``P(1) = I``."""
    A, B = np.eye(n, k=1), np.eye(n)[:, -1:]

    def rhs(t: float, p: np.ndarray) -> np.ndarray:
        P = p.reshape(n, n)
        return -(A.T @ P + P @ A - P @ B @ B.T @ P + np.eye(n)).ravel()

    P0 = solve_ivp(rhs, (1.0, 0.0), np.eye(n).ravel(), rtol=1e-10, atol=1e-12).y[:, -1]
    return float(x0 @ P0.reshape(n, n) @ x0)


def solve_case(n: int, N: int, x0: np.ndarray) -> tuple[float, float]:
    """Solve one case; return the wall time (s) and ``V(x0, 0)``."""
    axis = np.linspace(-2.0, 2.0, N)
    start = time.perf_counter()
    sol = solve_finite_horizon(
        integrator_chain,
        [axis] * n,
        control_box(-2.0, 2.0, 17),
        horizon=1.0,
        dt=0.05,
        running_cost=lambda x, u: np.sum(x**2, axis=1) + u[0] ** 2,
        terminal_cost=lambda x: np.sum(x**2, axis=1),
    )
    return time.perf_counter() - start, float(sol.value(x0))


def main() -> None:
    header = ("n", "N/axis", "nodes", "time [s]", "us/node", "V(x0)", "error")
    print(" ".join(f"{h:>8}" for h in header))
    for n, sizes in CASES.items():
        x0 = np.full(n, 0.5)
        exact = riccati_value(n, x0)
        for N in sizes:
            elapsed, v = solve_case(n, N, x0)
            us = 1e6 * elapsed / N**n
            print(f"{n:>8} {N:>8} {N**n:>8} {elapsed:>8.3f} {us:>8.2f} {v:>8.4f} {v - exact:>8.4f}")


if __name__ == "__main__":
    main()
