"""Synthetic camera images for scripted episodes: a head view and two wrist close-ups.

:func:`render_frames` draws one RGB frame per episode frame with Pillow, so that
tests and demo datasets carry real, content-bearing videos whose pixels follow
the recorded motion:

* **head** (and **head_right**, the second head eye 6 cm to the right): an
  oblique view from above and behind the robot. A world-fixed checker floor
  shifts and rotates with the base pose, a table carries the task objects, the
  trunk rises and falls with the torso, and both arms end in grippers (left
  blue, right orange) at their projected end-effector positions whose jaws open
  and close with the measured gripper opening (a dexterous hand is drawn as a
  gripper that follows its mean finger opening). An object moves with the hand(s)
  holding it during the ground-truth ``hold`` intervals and rests where it was
  put down otherwise.
* **left_wrist** / **right_wrist**: the wrist camera looking down past that
  gripper's two fingers. The fingers open and close; the table or floor below
  slides and zooms with the hand's motion; objects are projected from their
  positions relative to the hand, so a grasped object sits between the fingers.

Geometry uses the robot-base frame of :class:`phaselabel.episode.Episode`
(x forward, y left, z up, metres). Rendering is deterministic (no random
numbers) and fast: 1400–2500 frames/s at 160x120 on one core.

Example:
    >>> from phaselabel.datasets.synthetic import generate
    >>> from phaselabel.testing.render import render_frames
    >>> item = generate("pick_place", seed=0, fps=15.0)
    >>> frame = next(render_frames(item, "left_wrist", width=96, height=96))
    >>> frame.shape, frame.dtype.name
    ((96, 96, 3), 'uint8')
"""

from __future__ import annotations

import zlib
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray
from phaselabel.datasets.synthetic import SyntheticEpisode
from phaselabel.episode import ARMS, Arm
from phaselabel.errors import ConfigError, MissingExtraError

if TYPE_CHECKING:
    from PIL import ImageDraw

__all__ = ["CAMERAS", "Camera", "render_frames", "shoulder_centre"]

Camera = Literal["head", "head_right", "left_wrist", "right_wrist"]
CAMERAS: tuple[Camera, ...] = ("head", "head_right", "left_wrist", "right_wrist")
"""Every camera :func:`render_frames` draws (``head_right`` is the second head eye)."""

RGB = tuple[int, int, int]

# ---------------------------------------------------------------- scene constants (robot-base frame, m)
_TABLE_Z_M = 0.76  # table top height
_TABLE_X_M = (0.33, 0.88)  # near and far table edge
_TABLE_Y_M = 0.55  # half width of the table
_FLOOR_CELL_M = 0.5  # world-fixed floor checker
_TABLE_CELL_M = 0.05  # table-top texture seen by the wrist cameras
_HEAD_SPAN_Y_M = 1.4  # lateral extent of the head image
_HEAD_X0_M = -0.3  # floor point at the bottom image row
_HEAD_KX = 0.42  # image heights per metre forward
_HEAD_KZ = 0.40  # image heights per metre up
_HEAD_EYE_Y_M = {"head": 0.0, "head_right": -0.06}
_WRIST_TAN = 0.75  # tangent of the wrist camera's half field of view
_MAX_JAW_GAP_M = 0.10  # jaw gap at full opening (head view)
_SURFACES = frozenset({"table", "counter", "shelf", "floor"})

# Shoulder centre from the crouch parameter a = torso[:, 0] (mirrors phaselabel.datasets.synthetic).
_HIP_M = np.array([0.05, 0.0, 0.25])
_LEG_M, _TRUNK_M, _PITCH_GAIN, _CROUCH_REF = 0.30, 0.45, 0.12, 0.6
_SHOULDER_Y_M = 0.20
_REST_HAND_M = {"left": np.array([0.2, 0.26, 0.85]), "right": np.array([0.2, -0.26, 0.85])}

# ---------------------------------------------------------------- colours
_ARM_RGB: dict[Arm, RGB] = {"left": (40, 110, 230), "right": (240, 130, 30)}
_ARM_DARK: dict[Arm, RGB] = {"left": (20, 55, 120), "right": (130, 65, 10)}
_FLOOR_RGB = np.array([[150, 150, 158], [92, 96, 104]], dtype=np.uint8)
_TABLE_RGB = np.array([[176, 122, 72], [150, 100, 58]], dtype=np.uint8)
_TABLE_TOP: RGB = (170, 118, 70)
_TABLE_FRONT: RGB = (118, 80, 46)
_TRUNK: RGB = (70, 72, 80)
_OBJECT_RGB: dict[str, RGB] = {
    "cup": (220, 40, 50),
    "box": (215, 190, 110),
    "plate": (245, 245, 240),
    "bottle": (40, 170, 80),
    "tray": (150, 60, 170),
}


@dataclass(frozen=True)
class _Object:
    """One task object: its per-frame position and which hands hold it."""

    name: str
    rgb: RGB
    size_m: float
    pos: FloatArray  # (T, 3) robot-base frame, m
    held_by: dict[Arm, NDArray[np.bool_]]  # (T,) per arm


@dataclass(frozen=True)
class _Scene:
    """Everything the cameras draw, sampled per frame."""

    n_frames: int
    ee: dict[Arm, FloatArray]  # (T, 3), m
    opening: dict[Arm, FloatArray]  # (T,), 0 closed … 1 open
    shoulder: dict[Arm, FloatArray]  # (T, 3), m
    base_pose: FloatArray  # (T, 3) x m, y m, yaw rad
    objects: tuple[_Object, ...]


def render_frames(item: SyntheticEpisode, camera: str, *, width: int, height: int) -> Iterator[NDArray[np.uint8]]:
    """Draw one RGB frame per episode frame for ``camera``.

    Args:
        item: a generated episode with its ground truth (:func:`phaselabel.datasets.synthetic.generate`).
        camera: ``head``, ``head_right`` (second head eye), ``left_wrist`` or ``right_wrist``.
        width: image width, pixels (>= 16).
        height: image height, pixels (>= 16).

    Yields:
        (height, width, 3) uint8 RGB frames, ``item.episode.n_frames`` of them, in frame order.

    Raises:
        ConfigError: for an unknown camera or a size below 16 pixels.
        MissingExtraError: if Pillow is not installed.
    """
    if camera not in CAMERAS:
        raise ConfigError(f"unknown camera {camera!r}; valid cameras: {', '.join(CAMERAS)}")
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 16:
            raise ConfigError(f"render_frames {name} must be an integer >= 16 pixels, got {value!r}")
    try:
        from PIL import Image, ImageDraw
    except ImportError:  # pragma: no cover - Pillow ships with the video extra
        raise MissingExtraError("PIL", "video") from None
    scene = _scene(item)
    w, h = int(width), int(height)
    painter: _Painter
    if camera in _HEAD_EYE_Y_M:
        painter = _HeadView(scene, w, h, _HEAD_EYE_Y_M[camera])
    else:
        painter = _WristView(scene, "left" if camera == "left_wrist" else "right", w, h)
    for t in range(scene.n_frames):
        img = Image.fromarray(painter.background(t))
        painter.shapes(ImageDraw.Draw(img), t)
        yield np.asarray(img, dtype=np.uint8)


# ---------------------------------------------------------------- scene
def _scene(item: SyntheticEpisode) -> _Scene:
    ep = item.episode
    n = ep.n_frames
    ee: dict[Arm, FloatArray] = {}
    opening: dict[Arm, FloatArray] = {}
    shoulder: dict[Arm, FloatArray] = {}
    centre = shoulder_centre(ep.torso, n)
    for arm in ARMS:
        pos = ep.ee(arm)
        ee[arm] = np.asarray(pos, dtype=np.float64) if pos is not None else np.tile(_REST_HAND_M[arm], (n, 1))
        state = ep.left_gripper_state if arm == "left" else ep.right_gripper_state
        cmd = ep.gripper(arm)
        if state is not None:  # a gripper's opening in mm (0-100), a hand's mean openness (0-1)
            scale = 1.0 if (ep.left_effector if arm == "left" else ep.right_effector) == "hand" else 100.0
            opening[arm] = np.clip(np.asarray(state, dtype=np.float64) / scale, 0.0, 1.0)
        elif cmd is not None:
            opening[arm] = np.clip(np.asarray(cmd, dtype=np.float64), 0.0, 1.0)
        else:
            opening[arm] = np.ones(n)
        side = 1.0 if arm == "left" else -1.0
        shoulder[arm] = centre + np.array([0.0, side * _SHOULDER_Y_M, 0.0])
    base = np.zeros((n, 3)) if ep.base_pose is None else np.asarray(ep.base_pose, dtype=np.float64)
    return _Scene(
        n_frames=n,
        ee=ee,
        opening=opening,
        shoulder=shoulder,
        base_pose=base,
        objects=_objects(item, ee, opening),
    )


def shoulder_centre(torso: FloatArray | None, n: int) -> FloatArray:
    """Shoulder centre of the synthetic robot from its torso joints.

    Mirrors the kinematic model of :mod:`phaselabel.datasets.synthetic`: two 0.30 m leg links and a
    0.45 m trunk driven by the crouch joint ``a = torso[:, 0]``, trunk pitch ``0.12 (a - 0.6)``.

    Args:
        torso: (T, 4) torso joint positions, rad, or ``None`` (a fixed crouch of 0.8 rad).
        n: number of frames ``T`` (used when ``torso`` is ``None``).

    Returns:
        (T, 3) shoulder-centre position in the robot-base frame, m.
    """
    a = np.full(n, 0.8) if torso is None else np.asarray(torso, dtype=np.float64)[:, 0]
    pitch = _PITCH_GAIN * (a - _CROUCH_REF)
    z = _HIP_M[2] + 2.0 * _LEG_M * np.cos(a) + _TRUNK_M * np.cos(pitch)
    return np.stack([_HIP_M[0] + _TRUNK_M * np.sin(pitch), np.zeros(n), z], axis=1)


def _objects(item: SyntheticEpisode, ee: dict[Arm, FloatArray], opening: dict[Arm, FloatArray]) -> tuple[_Object, ...]:
    """Task objects held at some point, with positions that follow their holders (``hold`` labels)."""
    ts = item.episode.timestamps
    n = ts.shape[0]
    names: list[str] = []
    for arm in ARMS:
        for row in item.truth.labels.get(arm, ()):
            if row.target is not None and row.target not in _SURFACES and row.target not in names:
                names.append(row.target)
    out = []
    for name in names:
        held_by: dict[Arm, NDArray[np.bool_]] = {}
        for arm in ARMS:
            mask = np.zeros(n, dtype=bool)
            for row in item.truth.labels.get(arm, ()):
                if row.label == "hold" and row.target == name:
                    mask |= (ts >= row.start_s) & (ts < row.end_s)
            held_by[arm] = mask
        count = held_by["left"].astype(np.float64) + held_by["right"].astype(np.float64)
        held = count > 0
        if not held.any():
            continue
        pos_held = (ee["left"] * held_by["left"][:, None] + ee["right"] * held_by["right"][:, None]) / np.maximum(
            count, 1.0
        )[:, None]
        idx = np.arange(n)
        last = np.maximum.accumulate(np.where(held, idx, -1))  # last held frame at or before each frame
        last[last < 0] = int(np.argmax(held))  # before the first hold: where it will be picked up
        pos = pos_held[last]
        both = held_by["left"] & held_by["right"]
        width_m = [float(np.median(opening[a][held_by[a]])) * 0.1 for a in ARMS if held_by[a].any()]
        size = max(width_m) if width_m else 0.06
        if both.any():
            size = max(size, 0.8 * float(np.median(np.linalg.norm(ee["left"][both] - ee["right"][both], axis=1))))
        out.append(_Object(name=name, rgb=_object_rgb(name), size_m=max(size, 0.03), pos=pos, held_by=held_by))
    return tuple(out)


def _object_rgb(name: str) -> RGB:
    if name in _OBJECT_RGB:
        return _OBJECT_RGB[name]
    h = zlib.crc32(name.encode())
    return (60 + h % 180, 60 + (h >> 8) % 180, 60 + (h >> 16) % 180)


def _checker(x: FloatArray, y: FloatArray, cell_m: float) -> NDArray[np.intp]:
    """0/1 checker index of plane points ``(x, y)`` (any broadcastable shapes)."""
    return np.asarray((np.floor(x / cell_m) + np.floor(y / cell_m)).astype(np.intp) & 1)


class _Painter(ABC):
    """A camera: a numpy background per frame plus Pillow shapes drawn over it."""

    @abstractmethod
    def background(self, t: int) -> NDArray[np.uint8]:
        """(H, W, 3) background of frame ``t``."""

    @abstractmethod
    def shapes(self, draw: ImageDraw.ImageDraw, t: int) -> None:
        """Draw the shapes of frame ``t`` over its background."""


# ---------------------------------------------------------------- head view
class _HeadView(_Painter):
    """Oblique view from above and behind: u = lateral, v = forward distance and height."""

    def __init__(self, scene: _Scene, width: int, height: int, eye_y_m: float) -> None:
        self.scene, self.w, self.h, self.eye_y = scene, width, height, eye_y_m
        u = (np.arange(width) + 0.5) / width
        v = (np.arange(height) + 0.5) / height
        self.floor_y = ((0.5 - u) * _HEAD_SPAN_Y_M + eye_y_m)[None, :]  # (1, W) robot-frame y of floor pixels
        self.floor_x = ((1.0 - v) / _HEAD_KX + _HEAD_X0_M)[:, None]  # (H, 1) robot-frame x
        self.line_px = max(1, round(width / 60))

    def project(self, p: FloatArray) -> tuple[float, float]:
        """Pixel ``(u, v)`` of a robot-frame point ``p`` (3,), m."""
        u = self.w * (0.5 - (float(p[1]) - self.eye_y) / _HEAD_SPAN_Y_M)
        v = self.h * (1.0 - (float(p[0]) - _HEAD_X0_M) * _HEAD_KX - float(p[2]) * _HEAD_KZ)
        return u, v

    def px_per_m(self) -> float:
        return self.w / _HEAD_SPAN_Y_M

    def background(self, t: int) -> NDArray[np.uint8]:
        bx, by, yaw = self.scene.base_pose[t]
        c, s = np.cos(yaw), np.sin(yaw)
        wx = bx + c * self.floor_x - s * self.floor_y
        wy = by + s * self.floor_x + c * self.floor_y
        return np.asarray(_FLOOR_RGB[_checker(wx, wy, _FLOOR_CELL_M)])

    def shapes(self, draw: ImageDraw.ImageDraw, t: int) -> None:
        sc = self.scene
        x0, x1 = _TABLE_X_M
        top = [
            self.project(np.array(p))
            for p in ((x0, _TABLE_Y_M, _TABLE_Z_M), (x1, _TABLE_Y_M, _TABLE_Z_M), (x1, -_TABLE_Y_M, _TABLE_Z_M))
        ]
        top.append(self.project(np.array((x0, -_TABLE_Y_M, _TABLE_Z_M))))
        front = [
            top[0],
            top[3],
            self.project(np.array((x0, -_TABLE_Y_M, 0.0))),
            self.project(np.array((x0, _TABLE_Y_M, 0.0))),
        ]
        draw.polygon(front, fill=_TABLE_FRONT)
        draw.polygon(top, fill=_TABLE_TOP)
        # trunk: hips to shoulders, rising and falling with the torso
        hip_l, hip_r = self.project(np.array([0.0, 0.12, 0.25])), self.project(np.array([0.0, -0.12, 0.25]))
        sh_l, sh_r = self.project(sc.shoulder["left"][t]), self.project(sc.shoulder["right"][t])
        draw.polygon([hip_l, sh_l, sh_r, hip_r], fill=_TRUNK)
        held_now = [o for o in sc.objects if o.held_by["left"][t] or o.held_by["right"][t]]
        for obj in sc.objects:  # resting objects under the arms, held ones drawn with the hands
            if obj not in held_now:
                self._object(draw, obj, t)
        for arm in ARMS:
            self._arm(draw, arm, t)
        for obj in held_now:
            self._object(draw, obj, t)

    def _object(self, draw: ImageDraw.ImageDraw, obj: _Object, t: int) -> None:
        u, v = self.project(obj.pos[t])
        half = max(1.5, 0.5 * obj.size_m * self.px_per_m())
        tall = max(2.0, 0.09 * self.h)
        draw.rectangle([u - half, v - tall, u + half, v + 0.2 * tall], fill=obj.rgb, outline=(30, 30, 30))

    def _arm(self, draw: ImageDraw.ImageDraw, arm: Arm, t: int) -> None:
        sc = self.scene
        sh = self.project(sc.shoulder[arm][t])
        hand = self.project(sc.ee[arm][t])
        draw.line([sh, hand], fill=_ARM_DARK[arm], width=self.line_px + 1)
        gap = (0.015 + _MAX_JAW_GAP_M * float(sc.opening[arm][t])) * self.px_per_m()
        jaw_w = max(1.0, 0.018 * self.px_per_m())
        jaw_len = max(3.0, 0.07 * self.h)
        u, v = hand
        draw.rectangle([u - gap / 2 - jaw_w, v - 2, u + gap / 2 + jaw_w, v + 2], fill=_ARM_DARK[arm])
        for sign in (-1.0, 1.0):
            inner = u + sign * gap / 2
            outer = inner + sign * jaw_w
            draw.rectangle([min(inner, outer), v - jaw_len, max(inner, outer), v], fill=_ARM_RGB[arm])


# ---------------------------------------------------------------- wrist views
class _WristView(_Painter):
    """Camera on one wrist looking down past the fingers (image up = forward, image right = robot right)."""

    def __init__(self, scene: _Scene, arm: Arm, width: int, height: int) -> None:
        self.scene, self.arm, self.w, self.h = scene, arm, width, height
        self.a = (((np.arange(width) + 0.5) / width) * 2.0 - 1.0)[None, :]  # (1, W), right positive
        self.b = (((np.arange(height) + 0.5) / height) * 2.0 - 1.0)[:, None]  # (H, 1), down positive

    def background(self, t: int) -> NDArray[np.uint8]:
        sc = self.scene
        ex, ey, ez = sc.ee[self.arm][t]
        h_table = max(ez - _TABLE_Z_M, 0.03)
        tx = ex - self.b * h_table * _WRIST_TAN
        ty = ey - self.a * h_table * _WRIST_TAN
        on_table = (tx >= _TABLE_X_M[0]) & (tx <= _TABLE_X_M[1]) & (np.abs(ty) <= _TABLE_Y_M)
        h_floor = max(ez, 0.05)
        fx = ex - self.b * h_floor * _WRIST_TAN
        fy = ey - self.a * h_floor * _WRIST_TAN
        bx, by, yaw = sc.base_pose[t]
        c, s = np.cos(yaw), np.sin(yaw)
        floor = _FLOOR_RGB[_checker(bx + c * fx - s * fy, by + s * fx + c * fy, _FLOOR_CELL_M)]
        table = _TABLE_RGB[_checker(tx, ty, _TABLE_CELL_M)]
        return np.asarray(np.where(on_table[..., None], table, floor), dtype=np.uint8)

    def shapes(self, draw: ImageDraw.ImageDraw, t: int) -> None:
        sc = self.scene
        w, h = self.w, self.h
        ee = sc.ee[self.arm][t]
        opening = float(sc.opening[self.arm][t])
        gap = (0.10 + 0.50 * opening) * w
        held = None
        for obj in sc.objects:
            if obj.held_by[self.arm][t]:
                held = obj
                continue
            rel = obj.pos[t] - ee
            depth = float(-rel[2]) + 0.05
            if depth < 0.02:
                continue
            scale = 1.0 / (depth * _WRIST_TAN)
            u = w / 2 * (1.0 - float(rel[1]) * scale)
            v = h / 2 * (1.0 - float(rel[0]) * scale)
            r = min(0.5 * obj.size_m * scale * w / 2, float(w))
            if -r <= u <= w + r and -r <= v <= h + r:
                draw.ellipse([u - r, v - r, u + r, v + r], fill=obj.rgb, outline=(30, 30, 30))
        if held is not None:
            draw.rectangle([w / 2 - gap / 2, 0.42 * h, w / 2 + gap / 2, 0.80 * h], fill=held.rgb, outline=(30, 30, 30))
        finger_w = 0.14 * w
        for sign in (-1.0, 1.0):
            inner = w / 2 + sign * gap / 2
            outer = inner + sign * finger_w
            x0, x1 = min(inner, outer), max(inner, outer)
            draw.rectangle([x0, 0.38 * h, x1, h], fill=_ARM_RGB[self.arm], outline=_ARM_DARK[self.arm])
            draw.rectangle([x0, 0.38 * h, x1, 0.46 * h], fill=_ARM_DARK[self.arm])
        draw.rectangle([0.15 * w, 0.9 * h, 0.85 * w, h], fill=(45, 45, 50))
