"""Offscreen rendering of a plant's ``MjData`` to MP4/GIF videos and still images.

``Recorder`` wraps ``mujoco.Renderer`` at 640x480 with settings that keep CPU (llvmpipe)
rendering fast: no shadows by default and no multisampling. Polylines such as the predicted horizon
and the reference path are drawn into the scene as capsules, and ``Solid`` overlays (obstacles,
gates) as translucent geoms that take no part in the physics. ``try_make_recorder`` returns
``(None, reason)`` instead of raising when no OpenGL context can be created, so a closed-loop run
can carry on without video. Import ``sims`` before ``mujoco`` so that ``MUJOCO_GL`` (EGL by
default) is set before MuJoCo picks its OpenGL backend.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as iio2
import imageio.v3 as iio3
import mujoco  # imported after sims/__init__.py has chosen the OpenGL backend
import numpy as np

VIDEO_FORMATS = (".mp4", ".gif")


@dataclass(frozen=True)
class Polyline:
    """A polyline through ``points`` drawn as capsules of radius ``width`` (m) and colour ``rgba``.

    ``points`` is (N, 3) in world coordinates, or (N, 2) for paths on the floor, lifted to
    height ``z``; it is stored as an (N, 3) float array.
    """

    points: np.ndarray
    rgba: tuple[float, float, float, float] = (1.0, 0.35, 0.1, 1.0)
    width: float = 0.005
    z: float = 0.005

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] < 2:
            raise ValueError(f"polyline points must have shape (N >= 2, 2 or 3), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("polyline points must be finite")
        if not (np.isfinite(self.width) and self.width > 0):
            raise ValueError(f"polyline width must be positive, got {self.width}")
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), self.z)])
        object.__setattr__(self, "points", pts)


#: ``Solid.kind`` -> MuJoCo geom type and the number of ``size`` entries it takes
SOLIDS: dict[str, tuple[mujoco.mjtGeom, int]] = {
    "sphere": (mujoco.mjtGeom.mjGEOM_SPHERE, 1),
    "cylinder": (mujoco.mjtGeom.mjGEOM_CYLINDER, 2),
    "box": (mujoco.mjtGeom.mjGEOM_BOX, 3),
}


@dataclass(frozen=True)
class Solid:
    """A shape drawn into the scene only: ``kind`` "sphere" (``size`` = radius), "cylinder"
    (radius, half-height; axis along world z) or "box" (half-sizes x, y, z) at ``pos`` (m),
    turned by ``yaw`` (rad) about world z, in colour ``rgba``."""

    kind: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float] = (0.85, 0.25, 0.2, 0.45)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SOLIDS:
            raise ValueError(f"solid kind must be one of {sorted(SOLIDS)}, got {self.kind!r}")
        size = tuple(float(v) for v in np.atleast_1d(self.size))
        n = SOLIDS[self.kind][1]
        if len(size) != n or not all(np.isfinite(v) and v > 0 for v in size):
            raise ValueError(f"a {self.kind} needs {n} positive size(s), got {self.size!r}")
        pos = tuple(float(v) for v in np.asarray(self.pos, dtype=float).ravel())
        if len(pos) != 3 or not np.all(np.isfinite(pos)):
            raise ValueError(f"solid position must be 3 finite numbers, got {self.pos!r}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "pos", pos)


Overlay = Polyline | Solid


class _Video:
    """A video file being written: MP4 (H.264) through imageio-ffmpeg, GIF through Pillow."""

    def __init__(self, path: Path, fps: float) -> None:
        self._mp4 = path.suffix.lower() == ".mp4"
        if self._mp4:
            import imageio_ffmpeg

            imageio_ffmpeg.get_ffmpeg_exe()  # fail now rather than at the first frame
            self._writer = iio2.get_writer(
                path,
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                quality=7,
                macro_block_size=16,
            )
        else:
            self._writer = iio3.imopen(path, "w", plugin="pillow")
        self._duration_ms = 1000.0 / fps

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame."""
        if self._mp4:
            self._writer.append_data(frame)
        else:
            self._writer.write(frame, duration=self._duration_ms, loop=0)

    def close(self) -> None:
        """Finish the file."""
        self._writer.close()


def _check(
    model: mujoco.MjModel,
    path: str | Path | None,
    camera: str | int | mujoco.MjvCamera,
    size: tuple[int, int],
    fps: float,
) -> None:
    """Raise ``ValueError`` for arguments that would fail whatever the OpenGL backend."""
    if path is not None and Path(path).suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(f"video path must end in one of {VIDEO_FORMATS}, got {str(path)!r}")
    if isinstance(camera, str):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            cams = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"no camera {camera!r} in the model; cameras: {cams}")
    elif isinstance(camera, int) and not -1 <= camera < model.ncam:
        raise ValueError(f"camera id {camera} is outside [-1, {model.ncam})")
    if min(size) < 1:
        raise ValueError(f"image size must be positive, got {size}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")


class Recorder:
    """Renders ``MjData`` frames offscreen, optionally appending them to a video file.

    ``model``: the plant's model; its visual settings are edited for speed (``shadowsize``,
    ``offsamples = 0``) and its offscreen buffer is enlarged to ``width`` x ``height`` if needed.
    ``path``: video file (``.mp4`` or ``.gif``, chosen by extension) or ``None`` for no video.
    ``camera``: camera name, id (-1: MuJoCo's default free camera) or an ``MjvCamera``.
    ``fps``: video frame rate. ``shadowsize``: shadow map size, 0 for no shadows (clean shadows
    need about 2048 and cost more than half the frame rate on llvmpipe).
    ``max_geom``: scene capacity for model geoms plus overlay capsules.
    'legend': (name, rgba) entries drawn as colour swatches with their names in the bottom
    left corner of every frame; 'render' also takes a text readout for the top left corner.
    Text is drawn with MuJoCo's own overlay (mjr_overlay, mjr_rectangle).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        path: str | Path | None = None,
        *,
        width: int = 640,
        height: int = 480,
        camera: str | int | mujoco.MjvCamera = "chase",
        fps: float = 25.0,
        shadowsize: int = 0,
        max_geom: int = 10000,
        legend: Sequence[tuple[str, tuple[float, float, float, float]]] = (),
    ) -> None:
        _check(model, path, camera, (width, height), fps)
        model.vis.quality.shadowsize = shadowsize
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.camera = camera
        self.fps = float(fps)
        self.path = None if path is None else Path(path)
        self.legend = tuple(legend)
        self.frames_rendered = 0
        self.frames_written = 0
        self.render_seconds = 0.0
        # MuJoCo's own pipeline (what mujoco.Renderer does), kept open so that text can be
        # drawn over the scene with mjr_overlay before the pixels are read
        self._model = model
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        try:
            self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
            self._option, self._perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
            self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
            self._rect = mujoco.MjrRect(0, 0, width, height)
            self._rgb = np.empty((height, width, 3), dtype=np.uint8)
            self._camera = _camera(model, camera)
            self._video = None if self.path is None else _Video(self.path, self.fps)
        except Exception:
            self._free()
            raise

    @property
    def render_rate(self) -> float:
        """Average rendering speed so far in frames per second (0 before the first frame)."""
        return self.frames_rendered / self.render_seconds if self.render_seconds > 0 else 0.0

    def render(
        self,
        data: mujoco.MjData,
        lines: Sequence[Overlay] = (),
        readout: Sequence[tuple[str, str]] = (),
    ) -> np.ndarray:
        """Render the current scene with overlays 'lines' (polylines and solids), the legend
        and the text 'readout' ((label, value) rows, top left); return an (H, W, 3) uint8
        image."""
        start = time.perf_counter()
        self._gl.make_current()
        scene, context, rect = self._scene, self._context, self._rect
        mujoco.mjv_updateScene(
            self._model,
            data,
            self._option,
            self._perturb,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            scene,
        )
        for line in lines:
            self._draw(scene, line)
        mujoco.mjr_render(rect, scene, context)
        font, grid = mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos
        if readout:
            labels, values = ("\n".join(column) for column in zip(*readout, strict=True))
            mujoco.mjr_overlay(font, grid.mjGRID_TOPLEFT, rect, labels, values, context)
        if self.legend:
            self._draw_legend()
        mujoco.mjr_readPixels(self._rgb, None, rect, context)
        frame = np.flipud(self._rgb).copy()  # OpenGL rows run bottom-up
        self.render_seconds += time.perf_counter() - start
        self.frames_rendered += 1
        return frame

    def _draw_legend(self) -> None:
        """A colour swatch and the name of each legend entry, bottom left, on dark rows."""
        con = self._context
        pitch, pad, swatch = con.charHeight + 6, 8, 24
        width = (
            3 * pad + swatch + max(sum(con.charWidth[ord(c)] for c in n) for n, _ in self.legend)
        )
        for k, (name, rgba) in enumerate(reversed(self.legend)):  # the first entry on top
            row = mujoco.MjrRect(4, 4 + k * pitch, width, pitch)
            # mjr_rectangle moves the viewport to its rectangle; mjr_text is placed in it
            mujoco.mjr_rectangle(row, 0.1, 0.1, 0.1, 0.65)
            mujoco.mjr_text(
                mujoco.mjtFont.mjFONT_NORMAL.value,
                name,
                con,
                (2 * pad + swatch) / width,
                0.22,
                1.0,
                1.0,
                1.0,
            )
            bar = mujoco.MjrRect(row.left + pad, row.bottom + pitch // 2 - 3, swatch, 6)
            mujoco.mjr_rectangle(bar, *rgba[:3], 1.0)

    def capture(
        self,
        data: mujoco.MjData,
        lines: Sequence[Overlay] = (),
        readout: Sequence[tuple[str, str]] = (),
    ) -> np.ndarray:
        """Render a frame and append it to the video; return the frame."""
        if self._video is None:
            raise RuntimeError("this recorder has no video path (or is closed)")
        frame = self.render(data, lines, readout)
        self._video.append(frame)
        self.frames_written += 1
        return frame

    def snapshot(
        self, data: mujoco.MjData, path: str | Path, lines: Sequence[Overlay] = ()
    ) -> np.ndarray:
        """Render a frame and write it as an image file (format by extension, e.g. PNG)."""
        frame = self.render(data, lines)
        iio3.imwrite(path, frame)
        return frame

    def close(self) -> None:
        """Finish the video file and free the OpenGL context (safe to call twice)."""
        if getattr(self, "_video", None) is not None:
            self._video.close()
            self._video = None
        self._free()

    def _free(self) -> None:
        """Free the MuJoCo render context and the OpenGL context (once)."""
        if getattr(self, "_context", None) is not None:
            self._gl.make_current()
            self._context.free()
            self._context = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @staticmethod
    def _draw(scene: mujoco.MjvScene, line: Overlay) -> None:
        """Append ``line`` to ``scene``: a solid as one geom, a polyline as one capsule per
        segment."""
        if isinstance(line, Solid):
            if scene.ngeom >= scene.maxgeom:
                raise ValueError("the scene is full; create the recorder with a larger max_geom")
            geom_type, _ = SOLIDS[line.kind]
            size = np.zeros(3)
            size[: len(line.size)] = line.size
            c, s = np.cos(line.yaw), np.sin(line.yaw)
            mat = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom],
                geom_type,
                size,
                np.asarray(line.pos),
                mat.ravel(),
                np.asarray(line.rgba, dtype=np.float32),
            )
            scene.ngeom += 1
            return
        pts = line.points
        if scene.ngeom + len(pts) - 1 > scene.maxgeom:
            raise ValueError(
                f"the scene has room for {scene.maxgeom - scene.ngeom} more geoms but the polyline "
                f"has {len(pts) - 1} segments; create the recorder with a larger max_geom"
            )
        rgba = np.asarray(line.rgba, dtype=np.float32)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if np.linalg.norm(b - a) < 1e-9:
                continue
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(
                geom,
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                np.zeros(3),
                np.zeros(3),
                np.eye(3).ravel(),
                rgba,
            )
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, line.width, a, b)
            scene.ngeom += 1


def _camera(model: mujoco.MjModel, camera: str | int | mujoco.MjvCamera) -> mujoco.MjvCamera:
    """An MjvCamera for a model camera's name or id, -1 (the default free camera) or an
    MjvCamera (used as it is)."""
    if isinstance(camera, mujoco.MjvCamera):
        return camera
    cam = mujoco.MjvCamera()
    if isinstance(camera, str):
        camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if camera == -1:
        mujoco.mjv_defaultFreeCamera(model, cam)
    else:
        cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, camera
    return cam


#: the views of 'nmpc sim --camera': the model's chase camera, or a free camera fitted to
#: the scene from above at an angle ('overview') or straight down ('top')
VIEWS = ("chase", "overview", "top")


def fitted_camera(
    model: mujoco.MjModel, view: str, points: np.ndarray, aspect: float = 4 / 3
) -> str | mujoco.MjvCamera:
    """The camera of 'view' (see VIEWS): 'chase' is the model's camera of that name; the others
    are free cameras aimed at the middle of 'points' (M, 3) from far enough that a sphere
    around them (overview) or their xy box (top) fills the vertical field of view (the model's
    free-camera fovy) of an image 'aspect' wide per unit of height."""
    if view not in VIEWS:
        raise ValueError(f"camera must be one of {VIEWS}, got {view!r}")
    if view == "chase":
        return "chase"
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError("a fitted camera needs finite scene points (M, 3)")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half_fov = np.radians(model.vis.global_.fovy) / 2
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (lo + hi) / 2
    if view == "overview":
        radius = max(np.linalg.norm(hi - lo) / 2, 0.25)
        cam.distance = 1.15 * radius / np.sin(half_fov)
        cam.azimuth, cam.elevation = 120.0, -40.0
    else:
        half = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 / aspect, 0.25)
        cam.distance = 1.15 * half / np.tan(half_fov) + (hi[2] - lo[2]) / 2
        cam.azimuth, cam.elevation = 90.0, -90.0
    return cam


def try_make_recorder(
    model: mujoco.MjModel, path: str | Path | None = None, **options
) -> tuple[Recorder | None, str]:
    """A ``Recorder`` (arguments as there) and ``""``, or ``None`` and why it could not be made.

    Arguments that are wrong on any platform (extension, camera, size) still raise
    ``ValueError``; failing to create an OpenGL context or a video writer becomes the reason.
    """
    try:
        recorder = Recorder(model, path, **options)
    except ValueError:  # the arguments, checked first by Recorder on every platform
        raise
    except Exception as err:  # any backend failure (ImportError, FatalError, ...) is the reason
        backend = getattr(getattr(mujoco, "GLContext", None), "__module__", "none")
        env = os.environ.get("MUJOCO_GL", "<unset>")
        reason = (
            f"offscreen rendering unavailable (MUJOCO_GL={env}, OpenGL backend {backend}): "
            f"{type(err).__name__}: {err}"
        )
        return None, reason
    return recorder, ""
