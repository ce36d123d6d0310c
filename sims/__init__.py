"""MuJoCo plants, vehicle assets, offscreen rendering, closed-loop scenarios and ``nmpc sim``.

Importing any ``sims`` module runs this file first, so the OpenGL backend is chosen before MuJoCo
is imported (import ``sims`` before ``mujoco``): on Linux, headless EGL unless the user already
set ``MUJOCO_GL``. Without EGL and GL libraries the variable is left unset, because MuJoCo's EGL
backend then fails at ``import mujoco`` rather than when a renderer is made; elsewhere (macOS,
Windows) ``egl`` is not a valid backend, so MuJoCo's default is kept.
"""

import ctypes.util
import os
import sys


def _egl_available() -> bool:
    """Whether the EGL and OpenGL libraries that MuJoCo's EGL backend loads can be found."""
    gl = ctypes.util.find_library("OpenGL") or ctypes.util.find_library("GL")
    return bool(ctypes.util.find_library("EGL") and gl)


if sys.platform.startswith("linux") and "MUJOCO_GL" not in os.environ and _egl_available():
    os.environ["MUJOCO_GL"] = "egl"

#: the modules of nmpc.sims; import them by name (importing them imports MuJoCo)
__all__ = ["cli", "plants", "plots", "render", "runner", "scenarios"]
