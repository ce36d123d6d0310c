"""SQP (CasADi's 'sqpmethod'): Newton-type steps from QPs solved by a QP plugin of the wheel.

'qpsol' chooses the QP solver: 'qrqp' (the default, an active-set method for any sparse QP),
'hpipm' (a structure-exploiting interior-point method; it gets the transcription's stage
structure like Fatrop, 'layout.stage_layout') or 'osqp' (ADMM, to its tolerances).
'qpsol_options' go to the QP solver and are checked against its option list.
"""

from __future__ import annotations

import casadi as ca

from .layout import StageLayout, stage_layout
from .solvers import Solver, check_option, conic_option_types, register_solver, unified_outcome

#: the QP solvers' own quiet and accuracy defaults
QP_DEFAULTS = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000}},
    # HPIPM's default residual tolerances stall the SQP line search (P2); tight ones do not
    "hpipm": {
        "hpipm": {"res_g_max": 1e-10, "res_b_max": 1e-10, "res_d_max": 1e-10, "res_m_max": 1e-10}
    },
}
_OUTCOMES = {"Solve_Succeeded": "success", "Maximum_Iterations_Exceeded": "max_iter"}


@register_solver("sqp")
class SQP(Solver):
    """CasADi's SQP method with a QP solver of the wheel: qrqp (default), hpipm or osqp."""

    plugin = "sqpmethod"
    probe = {"qpsol": "qrqp", "print_header": False, "qpsol_options": QP_DEFAULTS["qrqp"]}

    @property
    def qpsol(self) -> str:
        return self.options.get("qpsol", "qrqp")

    def check_casadi_option(self, key: str, value):
        if key == "qpsol" and not ca.has_conic(value):
            raise ValueError(f"sqp option 'qpsol': no QP solver {value!r} in CasADi")
        if key == "qpsol_options":
            types = conic_option_types(self.options.get("qpsol", "qrqp"))
            for k, v in value.items():
                check_option(k, v, types, f"sqp ({self.options.get('qpsol', 'qrqp')})")
            if self.options.get("qpsol") == "hpipm" and {"N", "nx", "nu", "ng"} & set(value):
                raise ValueError("the hpipm stage structure is set from the transcription")
        return value

    def quiet_options(self, verbose: bool) -> dict:
        quiet = not verbose
        qp = {**QP_DEFAULTS.get(self.qpsol, {}), "error_on_fail": False}
        return {
            "print_time": False,
            "print_header": verbose,
            "print_iteration": verbose,
            "print_status": verbose,
            "qpsol": self.qpsol,
            "qpsol_options": qp if quiet else {"error_on_fail": False},
        }

    def nlpsol_options(self, options: dict, verbose: bool = False, layout=None) -> dict:
        opts = super().nlpsol_options(options, verbose)
        qp = {**self.quiet_options(verbose)["qpsol_options"], **options.get("qpsol_options", {})}
        if layout is not None:
            qp.update(N=layout.N, nx=layout.nx, nu=layout.nu, ng=layout.ng)
        return {**opts, "qpsol_options": qp}

    def layout(self, nlp) -> StageLayout | None:
        return stage_layout(nlp, "sqp with hpipm") if self.qpsol == "hpipm" else None

    def shared_functions(self) -> dict[str, str]:
        return {"hess_lag": "nlp_hess_l", "jac_fg": "nlp_jac_fg"}

    def outcome(self, stats: dict) -> tuple[str, str]:
        status = str(stats.get("return_status", "unknown"))
        return _OUTCOMES.get(status, unified_outcome(stats)), status
