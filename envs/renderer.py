"""Offscreen pyrender camera strip of the textured world.

Walls are vertical quads carrying their panel textures (see :mod:`envs.textures`), with a
floor and a ceiling of uniform gray. Rendering is flat (unlit, no sRGB conversion), so a
texel's gray level reaches the image unchanged; the camera's intrinsics come from
:class:`envs.camera.CameraModel` (``fx = fy = focal_px``, principal point at the strip's
centre), the far plane at ``max_range_m``.

Headless use: when ``PYOPENGL_PLATFORM`` is unset and there is no ``DISPLAY``, EGL is chosen
(``PYOPENGL_PLATFORM=egl``) before OpenGL is first imported. To override, set
``PYOPENGL_PLATFORM`` yourself (``egl``, ``osmesa``, or unset with a display for pyglet)
before the first env renders. ``LP_NUM_THREADS`` defaults to ``0`` (single-threaded Mesa
llvmpipe) so that processes forked after rendering can render too. pyrender and OpenGL are imported only when a renderer is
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
#: The renderer's origin (:func:`render_origin`) is a multiple of this, metres.
ORIGIN_GRID_M = 1024.0

_GL_NEAREST = 9728
_GL_LINEAR_MIPMAP_LINEAR = 9987
_GL_CLAMP_TO_EDGE = 33071

#: Replicated texels around each atlas block; shelf width and largest atlas side, texels.
ATLAS_PAD = 32
ATLAS_SHELF_WIDTH = 4096
ATLAS_MAX_TEXELS = 16384


def _import_pyrender() -> Any:
    if "PYOPENGL_PLATFORM" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["PYOPENGL_PLATFORM"] = "egl"
    # Mesa's llvmpipe rasterizer threads do not survive fork(): a child forked after this
    # process first rendered (multiprocessing "fork", gymnasium's AsyncVectorEnv default on
    # Linux) deadlocks in its first GL call. Single-threaded llvmpipe is fork-safe and no
    # slower on a strip this small. Ignored by hardware drivers; set it yourself to override.
    os.environ.setdefault("LP_NUM_THREADS", "0")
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


def render_origin(walls: np.ndarray) -> np.ndarray:
    """``(2,)`` world metres that the renderer takes its vertices and camera relative to:
    the walls' bounding-box centre rounded to a multiple of :data:`ORIGIN_GRID_M`.

    The GPU works in float32, which keeps only ~1 cm at 1e5 m and 6 cm at the schema's
    1e6 m: in world coordinates a world that far out rendered its edges pixels away from
    where the camera model puts them. Relative to this origin every vertex lies within
    512 m plus the world's half-extent. It is ``(0, 0)`` for a world centred within 512 m
    of the world origin (every built-in one), whose strips are therefore unchanged."""
    pts = np.asarray(walls, dtype=np.float64).reshape(-1, 2)
    # + 0.0: a centre just below zero rounds to -0.0, and x - (-0.0) turns a wall's -0.0 into 0.0.
    return np.round(0.5 * (pts.min(axis=0) + pts.max(axis=0)) / ORIGIN_GRID_M) * ORIGIN_GRID_M + 0.0


def texture_atlas(
    textures: WorldTextures, floor_gray: float, ceiling_gray: float
) -> tuple[np.ndarray, list[tuple[float, float, float, float]], tuple[float, float], tuple[float, float]]:
    """Pack every wall texture, and a floor and a ceiling block, into one uint8 atlas.

    Blocks are placed on shelves, each padded by :data:`ATLAS_PAD` replicated texels so
    the first mip levels do not bleed between walls. Atlas row 0 is texture ``v = 0``.

    Returns:
        ``atlas (H, W)`` uint8 with ``W`` a multiple of 4 (OpenGL's row alignment), one
        ``(u0, v0, u1, v1)`` rectangle per wall, and the ``(u, v)`` centres of the floor
        and ceiling blocks.
    """
    blocks = [wt.image for wt in textures.walls]
    blocks += [np.full((4, 4), int(round(g)), dtype=np.uint8) for g in (floor_gray, ceiling_gray)]
    pad = ATLAS_PAD
    width = max(ATLAS_SHELF_WIDTH, max(b.shape[1] for b in blocks) + 2 * pad)
    width += (-width) % 4
    places, x, y, shelf_h = [], 0, 0, 0
    for b in blocks:
        bw, bh = b.shape[1] + 2 * pad, b.shape[0] + 2 * pad
        if x + bw > width:
            x, y, shelf_h = 0, y + shelf_h, 0
        places.append((x, y))
        x, shelf_h = x + bw, max(shelf_h, bh)
    height = y + shelf_h
    if max(width, height) > ATLAS_MAX_TEXELS:
        raise ValueError(f"wall textures need a {width} x {height} atlas, over {ATLAS_MAX_TEXELS} texels")
    atlas = np.zeros((height, width), dtype=np.uint8)
    rects = []
    for b, (x, y) in zip(blocks, places):
        atlas[y : y + b.shape[0] + 2 * pad, x : x + b.shape[1] + 2 * pad] = np.pad(b, pad, mode="edge")
        x0, y0 = x + pad, y + pad
        rects.append((x0 / width, y0 / height, (x0 + b.shape[1]) / width, (y0 + b.shape[0]) / height))
    centre = [(0.5 * (r[0] + r[2]), 0.5 * (r[1] + r[3])) for r in rects[-2:]]
    return atlas, rects[:-2], centre[0], centre[1]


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
        atlas, wall_uv, floor_uv, ceiling_uv = texture_atlas(textures, floor_gray, ceiling_gray)
        # Nearest magnification keeps a panel edge a one-pixel step however close the wall
        # (linear spreads it over a texel, several pixels up close); trilinear
        # minification averages the grain of distant walls instead of aliasing it.
        sampler = pyrender.Sampler(
            magFilter=_GL_NEAREST,
            minFilter=_GL_LINEAR_MIPMAP_LINEAR,
            wrapS=_GL_CLAMP_TO_EDGE,
            wrapT=_GL_CLAMP_TO_EDGE,
        )
        # One primitive (one draw call) for everything: pyrender's per-primitive Python
        # overhead, not the GPU, dominates a frame this small.
        positions, uvs = [], []
        # Everything relative to a nearby origin: float32 vertices far from (0, 0) lose the
        # precision an edge's column needs (render_origin).
        self.origin = render_origin(walls)
        self._origin_pose = np.array([self.origin[0], self.origin[1], 0.0])  # subtracted from every camera pose
        local = np.asarray(walls, dtype=np.float64) - np.tile(self.origin, 2)
        for (x0, y0, x1, y1), (u0, v0, u1, v1) in zip(local, wall_uv):
            positions += [[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, wall_height_m], [x0, y0, wall_height_m]]
            uvs += [[u0, v0], [u1, v0], [u1, v1], [u0, v1]]  # v0: the floor end of the wall
        lo = local.reshape(-1, 2).min(axis=0) - camera.max_range_m
        hi = local.reshape(-1, 2).max(axis=0) + camera.max_range_m
        for z, uv in ((0.0, floor_uv), (wall_height_m, ceiling_uv)):
            positions += [[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]]
            uvs += [list(uv)] * 4  # a constant texel block: exactly the floor/ceiling gray
        quads = len(positions) // 4
        indices = (np.arange(quads, dtype=np.uint32)[:, None, None] * 4 + np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)).reshape(-1, 3)
        # pyrender flips a texture source upside down on upload; pre-flip so atlas row 0
        # stays at v = 0.
        texture = pyrender.Texture(source=np.ascontiguousarray(atlas[::-1]), source_channels="R", sampler=sampler)
        material = pyrender.MetallicRoughnessMaterial(baseColorTexture=texture, doubleSided=True)
        primitive = pyrender.Primitive(
            positions=np.asarray(positions, dtype=np.float32),
            texcoord_0=np.asarray(uvs, dtype=np.float32),
            indices=indices,
            material=material,
        )
        scene.add(pyrender.Mesh(primitives=[primitive]))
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
            self._gl = _open_context(self._pyrender, self.camera.width_px, self.camera.height_px)
        local = np.asarray(pose, float) - self._origin_pose
        self._scene.set_pose(self._camera_node, camera_pose_matrix(local, self.mount_height_m))
        color, _ = self._gl.render(self._scene, flags=self._flags)
        # Gray textures live in the red channel (single-channel GL textures).
        return np.ascontiguousarray(color[:, :, 0])

    def close(self) -> None:
        """Free the GL context; safe to call more than once."""
        if self._gl is not None:
            gl, self._gl = self._gl, None
            gl.delete()


def _open_context(pyrender: Any, width_px: int, height_px: int) -> Any:
    """The offscreen GL context of one renderer; ``DependencyNotInstalled`` saying what
    to set when none opens (a ``DISPLAY`` with no X server behind it sends pyglet after
    it, and its error names neither)."""
    try:
        return _safe_offscreen_class(pyrender)(width_px, height_px)
    except Exception as err:  # pyglet's, EGL's or OSMesa's own error types
        platform = os.environ.get("PYOPENGL_PLATFORM")
        if platform in (None, "", "pyglet"):
            advice = (f"pyglet was used, as DISPLAY is {os.environ.get('DISPLAY')!r}: without a working X display "
                      "there, set PYOPENGL_PLATFORM=egl (Mesa's libegl1), or unset DISPLAY")
        else:
            advice = (f"PYOPENGL_PLATFORM is {platform!r}: check that its library loads here "
                      "(egl: Mesa's libegl1; osmesa: libosmesa6)")
        raise DependencyNotInstalled(
            f"no OpenGL context for the camera ({type(err).__name__}: {err}); {advice}. Set it in the process's "
            "environment before the first env renders (OpenGL reads it once, when first imported)"
        ) from err


# pyrender's EGL platform calls eglTerminate on delete, which invalidates the display that
# every other context of this process shares (EGL_BAD_DISPLAY in any other env still open).
# Our renderers count the live EGL contexts and terminate the display only with the last;
# ``delete`` is also what pyrender's ``__del__`` calls, so an env dropped without
# ``close()`` cannot break the others either.
_live_egl: set[int] = set()
_safe_class: Any = None


def _safe_offscreen_class(pyrender: Any) -> Any:
    global _safe_class
    if _safe_class is None:

        class SafeOffscreenRenderer(pyrender.OffscreenRenderer):
            def _create(self) -> None:
                super()._create()
                if hasattr(self._platform, "_egl_display"):
                    _live_egl.add(id(self))

            def delete(self) -> None:
                _delete_offscreen(self, pyrender.OffscreenRenderer.delete)

        _safe_class = SafeOffscreenRenderer
    return _safe_class


def _delete_offscreen(gl: Any, base_delete: Any) -> None:
    platform = getattr(gl, "_platform", None)
    if platform is None:  # already deleted
        return
    if not hasattr(platform, "_egl_display"):
        base_delete(gl)
        return
    from OpenGL.EGL import eglDestroyContext, eglTerminate

    platform.make_current()
    gl._renderer.delete()
    if platform._egl_context is not None:
        eglDestroyContext(platform._egl_display, platform._egl_context)
        platform._egl_context = None
    _live_egl.discard(id(gl))
    if not _live_egl:
        eglTerminate(platform._egl_display)
    platform._egl_display = None
    gl._renderer = None
    gl._platform = None
