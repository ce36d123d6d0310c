import os

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("MUJOCO_GL", "egl")

#: every transcription with the options the core tests use (N = 50 intervals; collocation with
#: held controls, as benchmarks/PROBLEMS.md defines P1)
BACKENDS = [
    ("single_shooting", {}),
    ("multiple_shooting", {}),
    ("collocation", {"degree": 3, "scheme": "legendre", "controls": "interval"}),
    ("collocation", {"degree": 3, "scheme": "radau", "controls": "interval"}),
    ("piecewise_constant", {"segments": 50}),
    ("polynomial", {"order": 3, "segments": 10}),
]


def backend_id(b):
    name, opts = b
    return name + "".join(f"-{k}{v}" for k, v in opts.items())
