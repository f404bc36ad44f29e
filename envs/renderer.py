"""Offscreen pyrender camera strip of the textured world.

Walls are vertical quads carrying their panel textures (see :mod:`envs.textures`), with a
floor and a ceiling of uniform gray. Rendering is flat (unlit, no sRGB conversion), so a
texel's gray level reaches the image unchanged; the camera's intrinsics come from
:class:`envs.camera.CameraModel` (``fx = fy = focal_px``, principal point at the strip's
centre), the far plane at ``max_range_m``.

Headless use: when ``PYOPENGL_PLATFORM`` is unset and there is no ``DISPLAY``, EGL is chosen
(``PYOPENGL_PLATFORM=egl``) before OpenGL is first imported. To override, set
``PYOPENGL_PLATFORM`` yourself (``egl``, ``osmesa``, or unset with a display for pyglet)
before importing this module. pyrender and OpenGL are imported only when a renderer is
created; if they cannot load, :class:`gymnasium.error.DependencyNotInstalled` is raised.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

from envs.camera import CameraModel
from envs.textures import WorldTextures

#: Near clipping plane, metres; below any robot radius the scenario schema allows in use.
ZNEAR_M = 0.02

_GL_NEAREST = 9728
_GL_LINEAR_MIPMAP_LINEAR = 9987
_GL_CLAMP_TO_EDGE = 33071


def _import_pyrender() -> Any:
    if "PYOPENGL_PLATFORM" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["PYOPENGL_PLATFORM"] = "egl"
    try:
        import pyrender
    except Exception as err:  # ImportError, or OpenGL failing to find its platform library
        raise DependencyNotInstalled(
            f"pyrender/OpenGL could not be loaded ({type(err).__name__}: {err}). Install "
            "`pyrender` and a GL platform (EGL via Mesa's libegl1 for headless use), or set "
            "PYOPENGL_PLATFORM to one that works here."
        ) from err
    return pyrender


def camera_pose_matrix(pose: np.ndarray, mount_height_m: float) -> np.ndarray:
    """``(4, 4)`` camera-to-world matrix of an OpenGL camera (x right, y up, looking -z).

    ``pose`` is the robot's ``[x_m, y_m, heading_rad]``; the world's z axis points up.
    """
    c, s = np.cos(pose[2]), np.sin(pose[2])
    m = np.eye(4)
    m[:3, 0] = (s, -c, 0.0)  # image right = the robot's right
    m[:3, 1] = (0.0, 0.0, 1.0)  # image up = world up
    m[:3, 2] = (-c, -s, 0.0)  # the camera looks along -z = the robot's heading
    m[:3, 3] = (pose[0], pose[1], mount_height_m)
    return m


class StripRenderer:
    """Renders ``(height_px, width_px)`` uint8 strips; owns one GL context until :meth:`close`.

    Args:
        camera: the shared camera model.
        walls: ``(W, 4)`` wall segments, world metres.
        textures: the walls' textures, same order as ``walls``.
        wall_height_m: wall height, metres.
        floor_gray, ceiling_gray, background_gray: uniform gray levels (0..255).
    """

    def __init__(
        self,
        camera: CameraModel,
        walls: np.ndarray,
        textures: WorldTextures,
        wall_height_m: float,
        floor_gray: float,
        ceiling_gray: float,
        background_gray: float,
    ) -> None:
        pyrender = _import_pyrender()
        self._pyrender = pyrender
        self.camera = camera
        self.mount_height_m = camera.mount_height_m
        bg = background_gray / 255.0
        scene = pyrender.Scene(bg_color=[bg, bg, bg, 1.0], ambient_light=[1.0, 1.0, 1.0])
        # Nearest magnification keeps a panel edge a one-pixel step however close the wall
        # (linear spreads it over a texel, several pixels up close); trilinear
        # minification averages the grain of distant walls instead of aliasing it.
        sampler = pyrender.Sampler(
            magFilter=9729,
            minFilter=9729,
            wrapS=_GL_CLAMP_TO_EDGE,
            wrapT=_GL_CLAMP_TO_EDGE,
        )
        quad_uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], dtype=np.float32)
        quad_idx = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        primitives = []
        for (x0, y0, x1, y1), wt in zip(np.asarray(walls, dtype=np.float64), textures.walls):
            corners = np.array(
                [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, wall_height_m], [x0, y0, wall_height_m]],
                dtype=np.float32,
            )
            # OpenGL's first texture row is v = 0, the floor, as the texture's row 0.
            texture = pyrender.Texture(source=np.ascontiguousarray(wt.image), source_channels="R", sampler=sampler)
            material = pyrender.MetallicRoughnessMaterial(baseColorTexture=texture, doubleSided=True)
            primitives.append(
                pyrender.Primitive(positions=corners, texcoord_0=quad_uv, indices=quad_idx, material=material)
            )
        lo = np.asarray(walls).reshape(-1, 2).min(axis=0) - camera.max_range_m
        hi = np.asarray(walls).reshape(-1, 2).max(axis=0) + camera.max_range_m
        for z, gray in ((0.0, floor_gray), (wall_height_m, ceiling_gray)):
            plane = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]], dtype=np.float32)
            g = gray / 255.0
            material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[g, g, g, 1.0], doubleSided=True)
            primitives.append(pyrender.Primitive(positions=plane, indices=quad_idx, material=material))
        scene.add(pyrender.Mesh(primitives=primitives))
        cam = pyrender.IntrinsicsCamera(
            fx=camera.focal_px,
            fy=camera.focal_px,
            cx=camera.cx_px,
            cy=0.5 * camera.height_px,
            znear=ZNEAR_M,
            zfar=camera.max_range_m,
        )
        # The camera's pose is set explicitly each frame; nothing here asks the scene for
        # its bounds or centroid (pyrender 0.1.45's Mesh.bounds uses np.infty, gone in NumPy 2).
        self._camera_node = scene.add(cam, pose=np.eye(4))
        self._scene = scene
        self._flags = pyrender.RenderFlags.FLAT | pyrender.RenderFlags.SKIP_CULL_FACES
        self._gl: Any = None

    def render(self, pose: np.ndarray) -> np.ndarray:
        """``(height_px, width_px)`` uint8 strip seen from robot ``pose`` ``[x, y, phi]``; row 0 on top."""
        if self._gl is None:
            self._gl = self._pyrender.OffscreenRenderer(self.camera.width_px, self.camera.height_px)
            if hasattr(self._gl._platform, "_egl_display"):
                _live_egl.append(id(self._gl))
        self._scene.set_pose(self._camera_node, camera_pose_matrix(np.asarray(pose, float), self.mount_height_m))
        color, _ = self._gl.render(self._scene, flags=self._flags)
        # Gray textures live in the red channel (single-channel GL textures).
        return np.ascontiguousarray(color[:, :, 0])

    def close(self) -> None:
        """Free the GL context; safe to call more than once."""
        if self._gl is not None:
            gl, self._gl = self._gl, None
            _delete_offscreen(gl)


# pyrender's EGL platform calls eglTerminate on delete, which invalidates the display that
# every other context of this process shares (EGL_BAD_DISPLAY in any other env still open).
# Count this module's live EGL renderers and terminate the display only with the last one.
_live_egl: list[int] = []


def _delete_offscreen(gl: Any) -> None:
    platform = getattr(gl, "_platform", None)
    if platform is None or not hasattr(platform, "_egl_display"):
        gl.delete()
        return
    from OpenGL.EGL import eglDestroyContext, eglTerminate

    platform.make_current()
    gl._renderer.delete()
    if platform._egl_context is not None:
        eglDestroyContext(platform._egl_display, platform._egl_context)
        platform._egl_context = None
    if id(gl) in _live_egl:
        _live_egl.remove(id(gl))
    if not _live_egl:
        eglTerminate(platform._egl_display)
    platform._egl_display = None
    gl._renderer = None
    gl._platform = None
