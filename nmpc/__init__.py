"""nmpc: nonlinear model predictive control on CasADi.

The namespace maps the project's packages: ``nmpc.ocp`` (what the problem is),
``nmpc.transcription`` (how it becomes a finite NLP, and the solvers), ``nmpc.mpc`` (how the
loop closes), ``nmpc.sims`` (MuJoCo plants and rendering) and ``nmpc.benchmarks`` (the suite).
The names a user needs first are re-exported here::

    from nmpc import OCP, solve, MPC, ModelPlant, closed_loop
"""

__version__ = "0.2.0"

from .mpc import MPC, ModelPlant, closed_loop  # noqa: E402
from .ocp import OCP  # noqa: E402
from .transcription import resimulate, solve  # noqa: E402

__all__ = ["MPC", "OCP", "ModelPlant", "__version__", "closed_loop", "resimulate", "solve"]
