"""Scripted bimanual mobile manipulator: realistic episodes with exact ground truth.

The generator plays a continuous-time *script* — minimum-jerk arm submovements,
minimum-jerk base velocity profiles, torso raises and lowers, smoothstep
gripper ramps — and samples it at the requested frame rate. Every random number
of the script is drawn independently of the frame rate, so the same seed at
15 Hz and 30 Hz describes the same motion (only the measurement noise
differs). The script also writes the ground truth: when each stream moves by
itself (:attr:`GroundTruth.activity`), every gripper event, and canonical
per-arm and base labels.

Kinematic model (all positions in the robot-base frame: x forward, y left, z up):

* **Torso.** Four joints ``[knee, hip, waist_pitch, waist_yaw]`` driven by one
  crouch parameter ``a``: ``q = [a, -2a, a + 0.12 (a - 0.6), 0]``. Two 0.30 m leg
  links and a 0.45 m trunk put the shoulder centre at
  ``(0.05 + 0.45 sin φ, 0, 0.25 + 0.60 cos a + 0.45 cos φ)`` with trunk pitch
  ``φ = 0.12 (a - 0.6)``. A torso raise (``a`` decreasing) lifts both shoulders
  by 0.08–0.15 m while the arm joints stay fixed: torso-carried motion.
* **Arms.** Each hand position is scripted in the trunk frame (origin at the
  shoulder centre); the shoulders sit at ``y = ±0.20`` m. End effector =
  shoulder centre + ``R_y(φ)`` (trunk-frame position + tremor). Six arm joints
  are a smooth fixed nonlinear map of the shoulder-relative hand position
  (Jacobian singular values about 2.8–3.7 rad/m over the workspace), so the
  joints move at > 0.05 rad/s whenever the hand moves by itself faster than
  about 0.02 m/s, and stay constant otherwise. Every submovement covers
  >= 0.08 m in 0.8–3 s; consecutive submovements of one motion overlap
  (superposition), so a motion only stops where the script pauses.
* **Base.** Velocity-commanded (as on Galaxea): robot-frame forward m/s,
  lateral m/s, yaw rate rad/s, each move a minimum-jerk velocity profile; the
  base pose is derived by :meth:`phaselabel.episode.Episode.build`.
* **Grippers.** Normalised command (1 = open, 0 = closed; a grasp may stop at
  0.1–0.3), smoothstep ramps of 0.3–0.6 s whose starts lie on the
  ``(n + 1/2) / 30`` s grid, so at 10, 15, 20, 30 or 60 Hz the first sample of a
  ramp already differs from the previous one by more than 1e-3. The measured
  opening (mm, 0–100) follows the command with a 50 ms delay and a 0.12 s
  first-order lag, stops at the object's width while holding, and is noisy.
* **Dexterous hands** (``generate(..., hand=INSPIRE_HAND)``; :class:`HandModel`): the same script
  with a hand's behaviour — rest partly open, pre-shape wider during each reach, close and stop
  short of the command on the object, release to a partial opening, relax (close partly on
  nothing) at the end — per joint in device units (:attr:`SyntheticEpisode.fingers`), with
  rotation joints (thumb rotation, spread) that move unlike the flexing ones. The arms, base and
  torso move exactly as with grippers; only ramps that hands alone make draw extra numbers, from a
  separate stream.

Scenarios (:data:`SCENARIOS`; durations mostly 25–60 s, ``kitchen`` 90–115 s):
``pick_place`` (2–3 single-arm pick-and-places), ``handover`` (one arm picks
and passes the cup to the other, which closes before the giver opens; maybe
passed back), ``bimanual_lift`` (both hands lift one box together, 2–3 times),
``navigate_then_pick`` (drive, turn, maybe strafe, then pick and place),
``torso_raise`` (torso raise and lower while both arms are still, plus arm
work), ``async_bimanual`` (both arms work with 0.6–2 s offsets),
``mobile_manipulation`` (arms move while the base drives and turns),
``long_hold`` (10–20 s holding still), ``hesitation`` (0.15–0.3 s pauses inside
one reach; default tremor), ``tremor_still`` (long stillness with tremor, one
short pick by one arm, the other arm still throughout) and ``kitchen`` (the
demo sample: navigation, pick, handover, torso, shelf placement, bimanual
carry while driving, a last pick and place). Outside the benchmark suite,
:data:`POSSESSION_SCENARIOS`: ``missed_grasp`` and ``regrasp``.

Ground truth beyond activity and labels: every gripper event has a role
(:data:`EVENT_ROLES`: grasp, release, pre-grasp opening, missed grasp, relax,
regrasp) and every arm its possession intervals (:class:`PossessionTruth`).
With hands, events need not alternate: a release (to a partial opening) may be
followed by the next grasp's pre-shape, both opening.

Noise is white per frame (``noise_m`` on end effectors, 1e-4 rad on joints and
torso, 0.005 m/s and 0.01 rad/s on the base velocity, 0.3 mm on the gripper
state). Tremor is a band-limited (3–8 Hz) hand motion of ``tremor_m`` RMS per
axis on both hands, propagated to the arm joints. Neither is activity.

Example:
    >>> from phaselabel.datasets.synthetic import generate
    >>> sample = generate("pick_place", seed=3, fps=15.0)
    >>> sample.episode.left_ee.shape[1], sorted(sample.truth.activity)
    (3, ['base', 'left', 'right', 'torso'])
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise, product
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from phaselabel._shared.arrays import FloatArray
from phaselabel.episode import ARMS, Arm, Episode, ReferenceAnnotation
from phaselabel.errors import ConfigError

__all__ = [
    "CONTINUOUS_SCENARIOS",
    "DEX3_LEFT_HAND",
    "DEX3_RIGHT_HAND",
    "DEX10_HAND",
    "EVENT_ROLES",
    "HANDS",
    "INSPIRE_HAND",
    "POSSESSION_SCENARIOS",
    "SCENARIOS",
    "CompositionTruth",
    "EventRole",
    "Finger",
    "FingerSignals",
    "GripperEventTruth",
    "GroundTruth",
    "HandModel",
    "LabelInterval",
    "PossessionTruth",
    "SyntheticEpisode",
    "benchmark_suite",
    "continuous_suite",
    "generate",
    "minimum_jerk",
    "minimum_jerk_rate",
    "smoothstep",
]

Stream = Literal["left", "right", "base", "torso"]
EventRole = Literal["grasp", "release", "pre_grasp", "missed_grasp", "relax", "regrasp"]
FingerRole = Literal["flex", "rotation"]

EVENT_ROLES: tuple[EventRole, ...] = ("grasp", "release", "pre_grasp", "missed_grasp", "relax", "regrasp")
"""What each gripper event does (:attr:`GripperEventTruth.role`): ``grasp`` (a close blocked by an
object: a hold starts), ``release`` (an open that ends a hold), ``pre_grasp`` (an open while nothing
is held: a hand pre-shaping before a grasp, or reopening for another try), ``missed_grasp`` (a close
after an approach that ends on nothing), ``relax`` (a hand closing partly on nothing at the end of
the episode), ``regrasp`` (a loosening during a hold and the close that follows it; the hold goes on)."""

SCENARIOS: tuple[str, ...] = (
    "pick_place",
    "handover",
    "bimanual_lift",
    "navigate_then_pick",
    "torso_raise",
    "async_bimanual",
    "mobile_manipulation",
    "long_hold",
    "hesitation",
    "tremor_still",
    "kitchen",
)
"""The scenarios of the benchmark suite (:func:`benchmark_suite`)."""

POSSESSION_SCENARIOS: tuple[str, ...] = ("missed_grasp", "regrasp")
"""Scenarios :func:`generate` also accepts, outside the benchmark suite: ``missed_grasp`` (a close on
nothing after the approach, a corrective move, a second close that holds the cup; maybe a second
pick and place by the other arm) and ``regrasp`` (the hand loosens and closes again while it holds
the bottle on the table, then places it; maybe a second pick and place by the other arm)."""

CONTINUOUS_SCENARIOS: tuple[str, ...] = ("continuous_pick_place", "continuous_bimanual", "hesitation_substeps")
"""Scenarios :func:`generate` also accepts, outside the benchmark suite (:func:`continuous_suite`): pick and
places whose sub-steps (reach, grasp while moving, lift, carry, place, withdraw) flow into each other
without a stop, their ground truth split at every sub-step change (:attr:`GroundTruth.substeps`).
``continuous_pick_place`` (two, one arm after the other or the same arm twice) and
``continuous_bimanual`` (both arms at once, 0.6–2 s apart): between sub-steps the speed dips to 20–40 %
of the lower neighbouring peak and dwells there (0.25–0.5 s between the sub-steps' own movements, a
slow movement toward the next one keeps the hand going; the gripper closes and opens in these
valleys). ``hesitation_substeps``: the hand stops 0.15–0.4 s between sub-steps (a hesitation, not a
stop of the task), with tremor."""

ARM_LABELS: tuple[str, ...] = ("approach", "grasp", "hold", "release", "retract", "idle")
"""Canonical arm labels used in :attr:`GroundTruth.labels`."""

NAV_DIRECTIONS: tuple[str, ...] = ("forward", "backward", "left", "right", "turn_left", "turn_right")
"""Targets of ``NAV`` base labels (dominant robot-frame velocity component)."""

# ---------------------------------------------------------------- model constants
_MIN_FPS = 5.0
_LEG_MIN_M = 0.08  # smallest displacement of one arm submovement
_SHOULDER_Y_M = 0.20  # shoulder offset from the trunk centre line
_BASE_TO_HIP_M = np.array([0.05, 0.0, 0.25])
_LEG_LINK_M = 0.30
_TRUNK_M = 0.45
_CROUCH_REF = 0.6  # crouch parameter where the trunk is upright
_TRUNK_PITCH_GAIN = 0.12
_CROUCH_START_RANGE = (0.72, 0.85)  # crouch parameter at the episode start, rad
_GRIPPER_GRID_HZ = 30.0  # gripper ramps start at (n + 1/2) / 30 s
_GRIPPER_MAX_MM = 100.0
_GRIPPER_DELAY_S = 0.05
_GRIPPER_LAG_S = 0.12
_GRIPPER_NOISE_MM = 0.3
_JOINT_NOISE_RAD = 1e-4
_TORSO_NOISE_RAD = 1e-4
_BASE_NOISE = np.array([0.005, 0.005, 0.01])  # m/s, m/s, rad/s
_NAV_SCALE = np.array([0.05, 0.05, 0.10])  # base thresholds used to pick the dominant component
_TREMOR_BAND_HZ = (3.0, 8.0)
_TREMOR_COMPONENTS = 8
_TREMOR_DEFAULT_M = (0.002, 0.004)
_TREMOR_SCENARIOS = frozenset({"tremor_still", "hesitation", "hesitation_substeps"})
# Continuous motion (CONTINUOUS_SCENARIOS): sub-steps flowing into each other.
_FLOW_LEG_MIN_M = 0.12  # every sub-step's movement covers at least this
_FLOW_DIP = (0.2, 0.4)  # valley speed between sub-steps, fraction of the lower neighbouring peak
_FLOW_DWELL_S = (0.25, 0.5)  # from the end of one sub-step's movement to the start of the next
_FLOW_CREEP_S = (0.8, 1.1)  # the slow movement through a valley lasts the dwell plus this
_FLOW_PAUSE_S = (0.15, 0.4)  # a hesitation: the hand stops this long between sub-steps
_FLOW_GRID_HZ = 250.0  # valley depths are tuned, and their minima located, on this time grid
_FLOW_TUNE_STEPS = 40

# Dexterous hands, in normalised openness (1 = fully open, 0 = fully closed; see HandModel).
_HAND_REST = (0.60, 0.72)  # resting opening at the episode start
_HAND_PRESHAPE = (0.97, 1.0)  # pre-shape opening before a grasp, wider than rest and release
_HAND_CLOSE_SCALE = 0.5  # a hand's grasp command is the gripper's (0 or 0.1-0.3) halved: 0-0.15
_HAND_RELEASE = (0.62, 0.72)  # opening after a release, at least _HAND_RELEASE_CLEAR above the object
_HAND_RELEASE_CLEAR = 0.08
_HAND_RELAX_DROP = (0.28, 0.40)  # the relax at the end closes the hand by this much, on nothing
# Ramps that only hands make change the command by 0.25-0.4 only: 0.25-0.35 s keeps the first sample of
# each (>= 1/60 s after its start at 10-60 Hz) more than 1.5e-3 away from the previous one.
_HAND_RAMP_S = (0.25, 0.35)
_HAND_CONTACT_BASE, _HAND_CONTACT_PER_MM = 0.22, 0.30 / 85.0  # where an object of width w mm stops the fingers
_HAND_FINGER_SPREAD = 0.05  # per-finger offset of that contact (and of the regrasp margin)
_HAND_ROTATION_REST = (0.80, 0.95)  # thumb rotation / spread at rest
_HAND_ROTATION_OPPOSED = (0.15, 0.35)  # ... and after the first pre-shape, until the relax
_HAND_DELAY_S = 0.05
_HAND_LAG_S = 0.15
_HAND_NOISE = 0.003  # measured finger noise, normalised

# Arm joint map q = Q0 + A d + C (d * d), d = mirrored shoulder-relative hand position - P_REF.
_JOINT_A = np.array(
    [
        [0.4, 2.9, 0.3],
        [-2.1, 0.2, 1.5],
        [1.8, -0.3, 2.4],
        [0.5, 0.9, -1.1],
        [-0.6, 1.2, 0.8],
        [0.3, -1.0, 0.6],
    ]
)
_JOINT_C = np.array(
    [
        [0.3, -0.2, 0.4],
        [-0.4, 0.3, 0.2],
        [0.2, 0.5, -0.3],
        [-0.3, 0.2, 0.3],
        [0.4, -0.3, 0.2],
        [0.2, 0.3, -0.4],
    ]
)
_JOINT_Q0 = np.array([0.0, -0.6, 1.2, 0.0, 0.5, 0.0])
_JOINT_P_REF = np.array([0.30, 0.0, -0.25])
_JOINT_MIRROR = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0])  # right arm joint signs
_REST_TRUNK = {"left": np.array([0.12, 0.26, -0.30]), "right": np.array([0.12, -0.26, -0.30])}


# ---------------------------------------------------------------- profiles
def minimum_jerk(u: ArrayLike) -> FloatArray:
    """Minimum-jerk position profile ``10u³ − 15u⁴ + 6u⁵`` on normalised time.

    Args:
        u: normalised time (any shape); values outside [0, 1] are clipped.

    Returns:
        Progress in [0, 1], same shape as ``u`` (0.5 at ``u = 0.5``).
    """
    x = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return np.asarray(x**3 * (10.0 + x * (-15.0 + 6.0 * x)), dtype=np.float64)


def minimum_jerk_rate(u: ArrayLike) -> FloatArray:
    """Derivative of :func:`minimum_jerk` with respect to ``u``: ``30u²(1 − u)²``.

    Args:
        u: normalised time (any shape); zero outside [0, 1].

    Returns:
        Rate per unit normalised time (peak 1.875 at ``u = 0.5``), same shape as ``u``.
    """
    x = np.asarray(u, dtype=np.float64)
    inside = (x > 0.0) & (x < 1.0)
    return np.asarray(np.where(inside, 30.0 * x**2 * (1.0 - x) ** 2, 0.0), dtype=np.float64)


def smoothstep(u: ArrayLike) -> FloatArray:
    """Smoothstep ramp ``3u² − 2u³`` on normalised time (clipped to [0, 1])."""
    x = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return np.asarray(x * x * (3.0 - 2.0 * x), dtype=np.float64)


# ---------------------------------------------------------------- public records
@dataclass(frozen=True, kw_only=True)
class GripperEventTruth:
    """One scripted gripper event.

    Attributes:
        arm: which gripper.
        kind: ``close`` or ``open``.
        frame: first frame of the command ramp (the first frame whose command value
            differs from the previous frame's).
        t_s: ``frame / fps``, seconds.
        role: what the event does (one of :data:`EVENT_ROLES`); with parallel grippers in the
            suite scenarios every close is a ``grasp`` and every open a ``release``.
    """

    arm: Arm
    kind: Literal["close", "open"]
    frame: int
    t_s: float
    role: EventRole


@dataclass(frozen=True, kw_only=True)
class PossessionTruth:
    """One interval during which an arm holds an object, frames ``[start_frame, end_frame)``.

    Attributes:
        arm: the holding arm.
        target: the held object.
        start_frame: frame of the ``grasp`` close event (the onset of the close that the object stops).
        end_frame: frame of the ``release`` open event (``T`` if still held at the end).
        start_s: ``start_frame / fps``, seconds.
        end_s: ``end_frame / fps``, seconds.
    """

    arm: Arm
    target: str
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float


@dataclass(frozen=True, kw_only=True)
class CompositionTruth:
    """One act of both arms on one object (design §4.1): a handover or a bimanual grasp–lift–put-down.

    Attributes:
        kind: ``handover`` (``giver`` passes ``object`` to ``receiver``) or ``bimanual`` (both arms hold it).
        object: the object.
        giver, receiver: the arms of a handover (None for a bimanual act).
        start_s: handover: when the receiver's grasp starts (its approach is folded in); bimanual: when the
            first arm's grasp starts, seconds.
        end_s: handover: when the giver's release starts; bimanual: when the last arm's release starts, seconds.
    """

    kind: Literal["handover", "bimanual"]
    object: str
    giver: Arm | None
    receiver: Arm | None
    start_s: float
    end_s: float


@dataclass(frozen=True, kw_only=True)
class Finger:
    """One joint of a dexterous hand, in the device's own units.

    The direction of a joint is given by its two ends: ``open_value`` may be above or below
    ``closed_value`` (an *inverted* joint reads high when closed).

    Attributes:
        name: the joint's name in the hand model (dataset layouts rename it, e.g. ``pinky`` →
            ``kLeftHandPinky``).
        role: ``flex`` joints close the hand: their normalised openness is the hand command, and a held
            object stops them short of it. ``rotation`` joints (thumb rotation, finger spread) turn
            into opposition while the hand pre-shapes — the other way from the flexing joints, which
            open then — stay there through grasps, holds and releases, and turn back when the hand
            relaxes; nothing blocks them.
        open_value: device value of the fully open joint (``rotation``: its resting end).
        closed_value: device value of the fully closed joint (``rotation``: its opposed end).
    """

    name: str
    role: FingerRole = "flex"
    open_value: float
    closed_value: float

    def to_device(self, openness: ArrayLike) -> FloatArray:
        """Device values from normalised openness (1 = ``open_value``, 0 = ``closed_value``)."""
        u = np.asarray(openness, dtype=np.float64)
        return np.asarray(self.closed_value + (self.open_value - self.closed_value) * u, dtype=np.float64)

    def openness(self, value: ArrayLike) -> FloatArray:
        """Normalised openness from device values (inverse of :meth:`to_device`)."""
        v = np.asarray(value, dtype=np.float64)
        return np.asarray((v - self.closed_value) / (self.open_value - self.closed_value), dtype=np.float64)


@dataclass(frozen=True, kw_only=True)
class HandModel:
    """A dexterous hand: its joints in the order a dataset writes them.

    Attributes:
        name: model name (``inspire``, ``dex3_left``, ``dex3_right``, ``dex10``).
        fingers: the joints, in column order.
    """

    name: str
    fingers: tuple[Finger, ...]

    def __post_init__(self) -> None:
        if not any(f.role == "flex" for f in self.fingers):
            raise ConfigError(f"hand model {self.name!r} needs at least one 'flex' joint")
        for f in self.fingers:
            if not (math.isfinite(f.open_value) and math.isfinite(f.closed_value)) or f.open_value == f.closed_value:
                raise ConfigError(
                    f"hand model {self.name!r} joint {f.name!r}: open_value and closed_value must be finite and "
                    f"differ, got {f.open_value!r} and {f.closed_value!r}"
                )

    @property
    def n_joints(self) -> int:
        """Number of joints ``N``."""
        return len(self.fingers)

    @property
    def flex_indices(self) -> tuple[int, ...]:
        """Column indices of the ``flex`` joints (the ones that say how closed the hand is)."""
        return tuple(i for i, f in enumerate(self.fingers) if f.role == "flex")


def _inspire_finger(name: str, role: FingerRole = "flex") -> Finger:
    return Finger(name=name, role=role, open_value=1.0, closed_value=0.0)


INSPIRE_HAND = HandModel(
    name="inspire",
    fingers=(
        *(_inspire_finger(n) for n in ("pinky", "ring", "middle", "index", "thumb_bend")),
        _inspire_finger("thumb_rotation", "rotation"),
    ),
)
"""Inspire-like 6-joint hand: pinky, ring, middle, index, thumb bend, thumb rotation; values in [0, 1],
1 = open (the thumb rotation: 1 = at rest beside the palm, 0 = turned into opposition)."""

DEX3_LEFT_HAND = HandModel(
    name="dex3_left",
    fingers=(
        Finger(name="thumb_0", role="rotation", open_value=0.0, closed_value=-0.9),
        Finger(name="thumb_1", open_value=0.0, closed_value=0.9),
        Finger(name="thumb_2", open_value=0.0, closed_value=1.6),
        Finger(name="middle_0", open_value=0.0, closed_value=-1.45),
        Finger(name="middle_1", open_value=0.0, closed_value=-1.6),
        Finger(name="index_0", open_value=0.0, closed_value=-1.45),
        Finger(name="index_1", open_value=0.0, closed_value=-1.6),
    ),
)
"""Dex3-like 7-joint left hand, rad: thumb 0 (rotation), thumb 1–2, middle 0–1, index 0–1; the thumb
flexes towards positive angles, the fingers towards negative ones."""

DEX3_RIGHT_HAND = HandModel(
    name="dex3_right",
    fingers=(
        Finger(name="thumb_0", role="rotation", open_value=0.0, closed_value=0.9),
        Finger(name="thumb_1", open_value=0.0, closed_value=-0.9),
        Finger(name="thumb_2", open_value=0.0, closed_value=-1.6),
        Finger(name="index_0", open_value=0.0, closed_value=1.45),
        Finger(name="index_1", open_value=0.0, closed_value=1.6),
        Finger(name="middle_0", open_value=0.0, closed_value=1.45),
        Finger(name="middle_1", open_value=0.0, closed_value=1.6),
    ),
)
"""Dex3-like 7-joint right hand, rad: the left hand mirrored (index before middle, as Unitree writes it)."""

DEX10_HAND = HandModel(
    name="dex10",
    fingers=(
        Finger(name="joint_1", role="rotation", open_value=20.0, closed_value=200.0),  # thumb rotation
        Finger(name="joint_2", open_value=0.0, closed_value=250.0),  # thumb bend
        Finger(name="joint_3", open_value=250.0, closed_value=0.0),  # thumb tip: inverted
        Finger(name="joint_4", open_value=0.0, closed_value=250.0),  # index base
        Finger(name="joint_5", open_value=0.0, closed_value=250.0),  # index tip
        Finger(name="joint_6", open_value=0.0, closed_value=250.0),  # middle base
        Finger(name="joint_7", open_value=0.0, closed_value=250.0),  # middle tip
        Finger(name="joint_8", open_value=0.0, closed_value=250.0),  # ring
        Finger(name="joint_9", open_value=250.0, closed_value=0.0),  # pinky: inverted
        Finger(name="joint_10", role="rotation", open_value=230.0, closed_value=60.0),  # finger spread
    ),
)
"""10-joint hand in device units 0–250: joint 1 thumb rotation and joint 10 finger spread (``rotation``);
joints 2–9 flex, 0 = open … 250 = closed except the inverted joints 3 and 9 (250 = open)."""

HANDS: dict[str, HandModel] = {h.name: h for h in (INSPIRE_HAND, DEX3_LEFT_HAND, DEX3_RIGHT_HAND, DEX10_HAND)}
"""The built-in hand models by name."""


@dataclass(frozen=True, kw_only=True)
class FingerSignals:
    """Per-joint signals of one dexterous hand, in the device's units.

    Attributes:
        hand: the hand model (joint order, roles, ends).
        command: (T, N) commanded joint values.
        measured: (T, N) measured joint values: the command delayed and lagged, stopped short of it
            by a held object (flexing joints only), noisy, within the joint's range.
    """

    hand: HandModel
    command: FloatArray
    measured: FloatArray


@dataclass(frozen=True, kw_only=True)
class LabelInterval:
    """One ground-truth label row ``[start_s, end_s)``.

    Attributes:
        start_s: start, seconds from the episode start.
        end_s: end (exclusive), seconds.
        label: arm streams: approach | grasp | hold | release | retract | idle;
            base: ``NAV`` | ``idle``.
        target: the object name for arm labels other than idle; the direction
            (one of :data:`NAV_DIRECTIONS`) for ``NAV``; ``None`` for idle.
    """

    start_s: float
    end_s: float
    label: str
    target: str | None = None


@dataclass(frozen=True, kw_only=True)
class GroundTruth:
    """Exact ground truth of one synthetic episode.

    Attributes:
        scenario: scenario name.
        seed: script seed.
        fps: frame rate the episode was sampled at, Hz.
        activity: per stream (``left``, ``right``, ``base``, ``torso``), the sorted,
            disjoint ``(start_s, end_s)`` intervals during which the stream moves by
            itself. Torso-carried hand motion and tremor are not arm activity.
        events: every gripper event, sorted by frame (then arm), each with its role.
        labels: per stream (``left``, ``right``, ``base``), contiguous label rows
            covering ``[0, duration)`` with ``duration = T / fps``.
        possession: per arm (``left``, ``right``), the sorted, disjoint intervals during which it
            holds an object: from each ``grasp`` event to the ``release`` event that ends it.
        hands: per arm that ends in a dexterous hand, its model (joint order, roles, and each joint's
            open and closed device values, i.e. its direction); arms with a parallel gripper are absent.
        substeps: per arm, the sorted times (s) inside its activity where one sub-step flows into the
            next without a stop (the speed minimum between them, or the middle of a hesitation): phase
            boundaries of the ground truth beside those of the activity (the
            :data:`CONTINUOUS_SCENARIOS`; empty elsewhere).
        compositions: every handover and bimanual act, in time order.
    """

    scenario: str
    seed: int
    fps: float
    activity: dict[str, tuple[tuple[float, float], ...]]
    events: tuple[GripperEventTruth, ...]
    labels: dict[str, tuple[LabelInterval, ...]]
    possession: dict[str, tuple[PossessionTruth, ...]] = field(default_factory=dict)
    hands: dict[str, HandModel] = field(default_factory=dict)
    substeps: dict[str, tuple[float, ...]] = field(default_factory=dict)
    compositions: tuple[CompositionTruth, ...] = ()

    def activity_mask(self, stream: str, timestamps: ArrayLike) -> NDArray[np.bool_]:
        """Per-frame activity of ``stream``.

        Args:
            stream: ``left``, ``right``, ``base`` or ``torso``.
            timestamps: (T,) frame times, seconds.

        Returns:
            (T,) bool, True where a frame time lies inside an activity interval.
        """
        ts = np.asarray(timestamps, dtype=np.float64)
        mask = np.zeros(ts.shape, dtype=bool)
        for start, end in self.activity[stream]:
            mask |= (ts >= start) & (ts < end)
        return mask


@dataclass(frozen=True, kw_only=True)
class SyntheticEpisode:
    """A generated episode and its ground truth.

    Attributes:
        episode: the episode record.
        truth: its exact ground truth.
        fingers: per arm that ends in a dexterous hand, its per-joint command and measurement
            (the episode holds only their reduction, see :func:`generate`).
        ee_in_shoulder_m: per arm, (T, 3) the scripted end-effector position relative to its shoulder in
            the trunk frame, m, tremor included, without measurement noise: what arm joints are a function
            of (writers of joint-only layouts map it to their joints).
    """

    episode: Episode
    truth: GroundTruth
    fingers: dict[str, FingerSignals] = field(default_factory=dict)
    ee_in_shoulder_m: dict[str, FloatArray] = field(default_factory=dict)


# ---------------------------------------------------------------- script records
@dataclass(frozen=True)
class _Sub:
    """One minimum-jerk submovement: ``delta`` (3,) spread over ``[start_s, start_s + duration_s)``."""

    start_s: float
    duration_s: float
    delta: FloatArray


@dataclass(frozen=True)
class _Ramp:
    """One gripper (or hand) command ramp from ``v0`` to ``v1``, and what it does."""

    start_s: float
    duration_s: float
    v0: float
    v1: float
    role: EventRole

    @property
    def kind(self) -> Literal["close", "open"]:
        return "close" if self.v1 < self.v0 else "open"


@dataclass
class _Held:
    """One scripted hold: the object and the indices of its grasp and release ramps (``None``: still held)."""

    obj: str
    grasp: int
    release: int | None = None


@dataclass
class _ArmTrack:
    """Everything scripted for one arm (positions in the trunk frame, m).

    ``grip`` is the normalised command (hands: the openness of every flexing joint), ``rest`` its
    value at the start; ``rotation`` holds the ramps of a hand's rotation joints (normalised between
    their resting and opposed ends).
    """

    start: FloatArray
    pos: FloatArray
    grip: float = 1.0
    rest: float = 1.0
    hand: bool = False
    holding: str | None = None
    subs: list[_Sub] = field(default_factory=list)
    units: list[tuple[float, float]] = field(default_factory=list)
    ramps: list[_Ramp] = field(default_factory=list)
    contacts: list[list[float]] = field(default_factory=list)  # [start_s, end_s, width_mm]
    marks: list[tuple[float, str, str | None]] = field(default_factory=list)
    busy_until: float = 0.0
    rotation: list[_Ramp] = field(default_factory=list)
    rotation_rest: float = 1.0
    rotation_opposed: float = 1.0
    possessions: list[_Held] = field(default_factory=list)
    substeps: list[float] = field(default_factory=list)  # sub-step changes inside a motion, s


class _Script:
    """Continuous-time script of one episode, written by the scenario builders.

    ``rng`` draws everything the parallel-gripper script has always drawn, and the timing of a
    regrasp; ``effector_rng`` draws what only hands do (pre-shapes, releases to a partial opening,
    the relax), the reopening of a gripper inside the reach after a missed grasp, and how far a
    regrasp opens. None of these moves an arm or shifts a later action, so a scenario with hands
    moves its arms exactly as with grippers.
    """

    def __init__(
        self, rng: np.random.Generator, effector_rng: np.random.Generator, *, hands: frozenset[Arm] = frozenset()
    ) -> None:
        self.rng = rng
        self.effector_rng = effector_rng
        self.arms: dict[Arm, _ArmTrack] = {}
        for arm in ARMS:
            start = _REST_TRUNK[arm] + rng.uniform(-0.02, 0.02, size=3)
            self.arms[arm] = _ArmTrack(start=start.copy(), pos=start.copy(), marks=[(0.0, "idle", None)])
        for arm in ARMS:
            if arm in hands:
                track = self.arms[arm]
                track.hand = True
                track.rest = track.grip = self.eu(*_HAND_REST)
                track.rotation_rest = self.eu(*_HAND_ROTATION_REST)
                track.rotation_opposed = self.eu(*_HAND_ROTATION_OPPOSED)
        self.base: list[_Sub] = []
        self.base_marks: list[tuple[float, str, str | None]] = [(0.0, "idle", None)]
        self.torso: list[_Sub] = []  # delta[0] = change of the crouch parameter, rad
        self.crouch0 = float(rng.uniform(*_CROUCH_START_RANGE))
        self.crouch = self.crouch0
        self.busy_until = 0.0
        self.task = ""
        self.objects: tuple[str, ...] = ()
        self.compositions: list[CompositionTruth] = []

    # ------------------------------------------------------------ random helpers
    def u(self, lo: float, hi: float) -> float:
        """One uniform draw in ``[lo, hi)``."""
        return float(self.rng.uniform(lo, hi))

    def eu(self, lo: float, hi: float) -> float:
        """One uniform draw in ``[lo, hi)`` from the effector stream (see the class docstring)."""
        return float(self.effector_rng.uniform(lo, hi))

    def gap(self) -> float:
        """Stillness between activities: mostly 1–4 s, sometimes 0.5–1 s."""
        return self.u(0.5, 1.0) if self.rng.random() < 0.15 else self.u(1.0, 4.0)

    def pick_arm(self) -> Arm:
        return "left" if self.rng.random() < 0.5 else "right"

    def table_point(
        self,
        arm: Arm,
        *,
        x: tuple[float, float] = (0.40, 0.56),
        y: tuple[float, float] = (0.06, 0.30),
        z: tuple[float, float] = (-0.33, -0.26),
    ) -> FloatArray:
        """A grasp or place point on the table on ``arm``'s side, trunk frame, m."""
        side = 1.0 if arm == "left" else -1.0
        return np.array([self.u(*x), side * self.u(*y), self.u(*z)])

    def place_point(
        self,
        arm: Arm,
        ref: FloatArray,
        *,
        min_shift_m: float = 0.15,
        x: tuple[float, float] = (0.36, 0.58),
        y: tuple[float, float] = (0.04, 0.36),
        z: tuple[float, float] = (-0.33, -0.26),
    ) -> FloatArray:
        """A point on ``arm``'s side (ranges as in :meth:`table_point`) >= ``min_shift_m`` horizontally from ``ref``."""
        for _ in range(1000):
            p = self.table_point(arm, x=x, y=y, z=z)
            if float(np.hypot(*(p[:2] - ref[:2]))) >= min_shift_m:
                return p
        raise RuntimeError("script bug: no place point satisfies the constraints")  # pragma: no cover

    def up(self, lo: float = 0.08, hi: float = 0.13) -> FloatArray:
        return np.array([0.0, 0.0, self.u(lo, hi)])

    # ------------------------------------------------------------ primitive scripting
    def mark(self, arm: Arm, t: float, label: str, target: str | None) -> None:
        self.arms[arm].marks.append((t, label, target))

    def _duration(self, length_m: float) -> float:
        """Duration of one submovement of ``length_m``: 0.8–3 s, peak speed >= 0.08 m/s."""
        dur = 0.8 + 3.5 * length_m + self.u(-0.15, 0.15)
        return float(np.clip(dur, 0.8, min(3.0, 1.875 * length_m / 0.08)))

    def plan(
        self, deltas: Sequence[FloatArray], pauses: Mapping[int, float] | None = None
    ) -> list[tuple[float, float]]:
        """Timing ``(offset_s, duration_s)`` of consecutive submovements.

        A submovement starts when 55–75 % of the previous one is done (overlapping
        submovements superpose into one smooth motion), or ``pauses[i]`` seconds after
        the previous one ends (a hesitation inside one reach).
        """
        timing: list[tuple[float, float]] = []
        for i, d in enumerate(deltas):
            length = float(np.linalg.norm(d))
            if length < _LEG_MIN_M - 1e-9:
                raise RuntimeError(f"script bug: submovement of {length:.3f} m is below {_LEG_MIN_M} m")
            dur = self._duration(length)
            if not timing:
                offset = 0.0
            elif pauses and i in pauses:  # after everything before it has stopped
                offset = max(o + d for o, d in timing) + pauses[i]
            else:
                offset = timing[-1][0] + timing[-1][1] * self.u(0.55, 0.75)
            timing.append((offset, dur))
        return timing

    def apply(self, arm: Arm, t: float, deltas: Sequence[FloatArray], timing: Sequence[tuple[float, float]]) -> float:
        """Add one motion unit (submovements ``deltas`` timed by ``timing``) at ``t``; returns its end."""
        track = self.arms[arm]
        if t < track.busy_until - 1e-9:
            raise RuntimeError(f"script bug: {arm} arm motion at {t:.3f} s overlaps its previous action")
        end = t
        for d, (offset, dur) in zip(deltas, timing, strict=True):
            track.subs.append(_Sub(t + offset, dur, np.asarray(d, dtype=np.float64)))
            track.pos = track.pos + d
            end = max(end, t + offset + dur)
        track.units.append((t, end))
        track.busy_until = end
        self.busy_until = max(self.busy_until, end)
        return end

    def prepare(
        self, arm: Arm, waypoints: Sequence[FloatArray], *, hesitate: int = 0
    ) -> tuple[list[FloatArray], list[tuple[float, float]]]:
        """Submovements and their timing that take ``arm`` from its current position through ``waypoints``.

        Args:
            arm: which arm.
            waypoints: trunk-frame positions to pass near, m; the motion ends exactly on the last
                one. A via point closer than 0.08 m to its predecessor is skipped.
            hesitate: number of brief pauses (0.15–0.3 s) inside the longest leg, which is
                split into same-direction pieces (one motion unit all the same).

        Returns:
            ``(deltas, timing)`` for :meth:`apply`.
        """
        pts = [self.arms[arm].pos]
        for i, w in enumerate(waypoints):  # skip via points that would make a leg shorter than _LEG_MIN_M
            if np.linalg.norm(w - pts[-1]) < _LEG_MIN_M:
                if i < len(waypoints) - 1:
                    continue
                while len(pts) > 1 and np.linalg.norm(w - pts[-1]) < _LEG_MIN_M:
                    pts.pop()
            pts.append(w)
        deltas = [np.asarray(b - a, dtype=np.float64) for a, b in pairwise(pts)]
        pauses: dict[int, float] = {}
        if hesitate:
            lengths = [float(np.linalg.norm(d)) for d in deltas]
            k = int(np.argmax(lengths))
            cuts = [self.u(0.35, 0.65)] if hesitate == 1 else [self.u(0.28, 0.40), self.u(0.60, 0.72)]
            fractions = np.diff(np.concatenate(([0.0], cuts, [1.0])))
            if lengths[k] * fractions.min() < _LEG_MIN_M:  # keep every piece >= _LEG_MIN_M
                fractions = np.full(len(fractions), 1.0 / len(fractions))
                if lengths[k] * fractions[0] < _LEG_MIN_M:
                    raise RuntimeError(f"script bug: a {lengths[k]:.3f} m leg is too short for {hesitate} pause(s)")
            pieces = [deltas[k] * f for f in fractions]
            deltas = deltas[:k] + pieces + deltas[k + 1 :]
            pauses = {k + j: self.u(0.15, 0.3) for j in range(1, len(pieces))}
        return deltas, self.plan(deltas, pauses)

    def move(self, arm: Arm, t: float, waypoints: Sequence[FloatArray], *, hesitate: int = 0) -> float:
        """Move ``arm`` through ``waypoints`` as one motion unit starting at ``t``; returns its end, s."""
        deltas, timing = self.prepare(arm, waypoints, hesitate=hesitate)
        return self.apply(arm, t, deltas, timing)

    def ramp(
        self, arm: Arm, t: float, value: float, *, role: EventRole, duration_s: float | None = None
    ) -> tuple[float, float]:
        """Ramp the gripper command to ``value`` starting on the first grid time >= ``t``; returns (start, end).

        The duration is drawn (0.3–0.6 s) unless ``duration_s`` is given.
        """
        track = self.arms[arm]
        start = _grid_time(t)
        dur = self.u(0.3, 0.6) if duration_s is None else duration_s
        track.ramps.append(_Ramp(start, dur, track.grip, value, role))
        track.grip = value
        return start, start + dur

    def preshape(self, arm: Arm, start: float, end: float) -> None:
        """Open wider during a reach ``[start, end)`` that leads to a grasp, where the arm needs to.

        A hand pre-shapes: it opens from its current opening to 0.97–1 (its rotation joints turn into
        opposition the first time). A gripper closed on nothing (after a missed grasp) reopens fully.
        The opening starts 10–35 % into the reach, lasts 0.25–0.35 s and ends before the reach does.
        """
        track = self.arms[arm]
        if track.hand:
            target = self.eu(*_HAND_PRESHAPE)
        elif track.grip < 1.0 and track.holding is None:
            target = 1.0
        else:
            return
        t0 = start + self.eu(0.10, 0.35) * (end - start)
        ramp_start, ramp_end = self.ramp(
            arm, t0, target, role="pre_grasp", duration_s=min(self.eu(*_HAND_RAMP_S), end - _grid_time(t0))
        )
        if track.hand and not track.rotation:
            track.rotation.append(
                _Ramp(ramp_start, ramp_end - ramp_start, track.rotation_rest, track.rotation_opposed, "pre_grasp")
            )

    def _close_value(self, arm: Arm) -> float:
        """A grasp command: 0 or 0.1–0.3 (a hand: half that, it squeezes)."""
        value = 0.0 if self.rng.random() < 0.5 else self.u(0.1, 0.3)
        return value * _HAND_CLOSE_SCALE if self.arms[arm].hand else value

    def _occupy(self, arm: Arm, until: float) -> None:
        self.arms[arm].busy_until = until
        self.busy_until = max(self.busy_until, until)

    # ------------------------------------------------------------ skills
    def approach(
        self,
        arm: Arm,
        t: float,
        obj: str,
        grasp: FloatArray,
        *,
        hesitate: int = 0,
        pre: FloatArray | None = None,
        arrive_after: float = 0.0,
    ) -> float:
        """Reach a pre-grasp point (above ``grasp`` unless ``pre`` is given), then ``grasp``.

        The reach starts at ``t``, or later so that it ends no earlier than ``arrive_after``.
        Returns the end of the reach, s.
        """
        pre_grasp = grasp + self.up() if pre is None else pre
        deltas, timing = self.prepare(arm, [pre_grasp, grasp], hesitate=hesitate)
        total = max(offset + dur for offset, dur in timing)
        start = max(t, arrive_after - total)
        self.mark(arm, start, "approach", obj)
        end = self.apply(arm, start, deltas, timing)
        self.preshape(arm, start, end)
        return end

    def close(self, arm: Arm, t: float, obj: str, width_mm: float) -> float:
        """Pause, close on ``obj`` (command to 0 or to 0.1–0.3), pause; returns when the hold begins, s."""
        self.mark(arm, t, "grasp", obj)
        track = self.arms[arm]
        value = self._close_value(arm)  # drawn before the pause, as always
        start, end = self.ramp(arm, t + self.u(0.1, 0.3), value, role="grasp")
        track.contacts.append([start, math.inf, width_mm])
        track.possessions.append(_Held(obj, len(track.ramps) - 1))
        track.holding = obj
        ready = end + self.u(0.1, 0.3)
        self._occupy(arm, ready)
        self.mark(arm, ready, "hold", obj)
        return ready

    def open(self, arm: Arm, t: float) -> float:
        """Pause, open the gripper fully (a hand: to 0.62–0.72, clear of the object), pause.

        Returns when the arm may retract, s.
        """
        track = self.arms[arm]
        self.mark(arm, t, "release", track.holding)
        value = 1.0
        if track.hand:
            clear = _hand_contact(track.contacts[-1][2]) + _HAND_FINGER_SPREAD + _HAND_RELEASE_CLEAR
            value = max(self.eu(*_HAND_RELEASE), clear)
        _, end = self.ramp(arm, t + self.u(0.1, 0.3), value, role="release")
        track.contacts[-1][1] = end
        track.possessions[-1].release = len(track.ramps) - 1
        track.holding = None
        ready = end + self.u(0.1, 0.3)
        self._occupy(arm, ready)
        return ready

    def retract(self, arm: Arm, t: float, obj: str | None) -> float:
        """Withdraw upward and back to the rest pose; the arm is idle afterwards. Returns the end, s."""
        self.mark(arm, t, "retract", obj)
        track = self.arms[arm]
        end = self.move(arm, t, [track.pos + self.up(), track.start + self.rng.uniform(-0.015, 0.015, size=3)])
        self.mark(arm, end, "idle", None)
        return end

    def pick(self, arm: Arm, t: float, obj: str, grasp: FloatArray, width_mm: float, *, hesitate: int = 0) -> float:
        """Approach ``grasp`` and close on ``obj``; returns when the hold begins, s."""
        end = self.approach(arm, t, obj, grasp, hesitate=hesitate)
        return self.close(arm, end, obj, width_mm)

    def place(self, arm: Arm, t: float, place: FloatArray, *, hesitate: int = 0) -> float:
        """Carry the held object to ``place`` (lift, transport, lower), release it and retract."""
        track = self.arms[arm]
        obj = track.holding
        end = self.move(arm, t, [track.pos + self.up(), place + self.up(), place], hesitate=hesitate)
        return self.retract(arm, self.open(arm, end), obj)

    def pick_place(
        self,
        arm: Arm,
        t: float,
        obj: str,
        width_mm: float,
        *,
        grasp: FloatArray | None = None,
        place: FloatArray | None = None,
        hesitate: tuple[int, int] = (0, 0),
        hold_s: float = 0.0,
    ) -> float:
        """Pick ``obj`` from the table, optionally hold it lifted and still for ``hold_s``, place it elsewhere.

        Args:
            arm: which arm.
            t: start of the approach, s.
            obj: object name.
            width_mm: object width, where the measured gripper opening stops, mm.
            grasp: grasp point (trunk frame, m); drawn on the table if omitted.
            place: place point; drawn at least 0.15 m from ``grasp`` if omitted.
            hesitate: pauses inside the approach and inside the transport.
            hold_s: stillness after an extra lift, s (0: no extra lift).

        Returns:
            End of the retract, s.
        """
        g = self.table_point(arm) if grasp is None else grasp
        p = self.place_point(arm, g, min_shift_m=0.17 if hesitate[1] else 0.15) if place is None else place
        t = self.pick(arm, t, obj, g, width_mm, hesitate=hesitate[0])
        if hold_s > 0.0:
            t = self.move(arm, t, [self.arms[arm].pos + self.up(0.10, 0.18)]) + hold_s
        return self.place(arm, t, p, hesitate=hesitate[1])

    def missed_close(self, arm: Arm, t: float, obj: str) -> float:
        """Pause, close as on ``obj`` but on nothing (it is not where the hand is), pause; returns the end, s.

        Labelled ``grasp`` of ``obj``; no hold starts, and the measured state follows the command.
        """
        self.mark(arm, t, "grasp", obj)
        value = self._close_value(arm)
        _, end = self.ramp(arm, t + self.u(0.1, 0.3), value, role="missed_grasp")
        ready = end + self.u(0.2, 0.5)
        self._occupy(arm, ready)
        return ready

    def regrasp(self, arm: Arm, t: float) -> float:
        """Loosen the grip on the held object (open until clear of it) and close on it again; returns the end, s.

        The hold goes on throughout (no label changes): both ramps are ``regrasp`` events. Its timing
        comes from the script stream (grippers and hands regrasp at the same times), only the opening
        from the effector stream.
        """
        track = self.arms[arm]
        width_mm = track.contacts[-1][2]
        closed = track.grip
        if track.hand:
            loosen = _hand_contact(width_mm) + _HAND_FINGER_SPREAD + self.eu(0.08, 0.14)
        else:
            loosen = min(1.0, width_mm / _GRIPPER_MAX_MM + self.eu(0.10, 0.20))
        _, end = self.ramp(arm, t, loosen, role="regrasp", duration_s=self.u(*_HAND_RAMP_S))
        _, end = self.ramp(arm, end + self.u(0.2, 0.5), closed, role="regrasp", duration_s=self.u(*_HAND_RAMP_S))
        ready = end + self.u(0.2, 0.5)
        self._occupy(arm, ready)
        return ready

    def relax(self) -> None:
        """Every hand closes partly on nothing once all activity is over (the episode's end is drawn after).

        Each starts 0.2–0.6 s after the last activity and lasts 0.25–0.35 s; rotation joints turn back to rest.
        Changes nothing for grippers, and not :attr:`busy_until`.
        """
        for arm in ARMS:
            track = self.arms[arm]
            if not track.hand:
                continue
            value = max(0.05, track.grip - self.eu(*_HAND_RELAX_DROP))
            start, end = self.ramp(
                arm, self.busy_until + self.eu(0.2, 0.6), value, role="relax", duration_s=self.eu(*_HAND_RAMP_S)
            )
            if track.rotation:
                track.rotation.append(_Ramp(start, end - start, track.rotation_opposed, track.rotation_rest, "relax"))

    def nav(self, t: float, direction: str, *, arc_rad: float = 0.0) -> float:
        """One base move in ``direction`` starting at ``t``; returns its end, s.

        Forward 1–2 m over 3–6 s, backward 0.4–0.9 m over 2–4 s, strafes 0.25–0.6 m
        over 2–3.5 s, turns of 45–120° over 2–4 s; ``arc_rad`` adds a heading change to
        a forward or backward move.
        """
        if direction == "forward":
            delta, dur = np.array([self.u(1.0, 2.0), 0.0, arc_rad]), self.u(3.0, 6.0)
        elif direction == "backward":
            delta, dur = np.array([-self.u(0.4, 0.9), 0.0, arc_rad]), self.u(2.0, 4.0)
        elif direction in ("left", "right"):
            sign = 1.0 if direction == "left" else -1.0
            delta, dur = np.array([0.0, sign * self.u(0.25, 0.6), 0.0]), self.u(2.0, 3.5)
        else:
            sign = 1.0 if direction == "turn_left" else -1.0
            delta, dur = np.array([0.0, 0.0, sign * math.radians(self.u(45.0, 120.0))]), self.u(2.0, 4.0)
        self.base.append(_Sub(t, dur, delta))
        self.base_marks.append((t, "NAV", _nav_direction(delta)))
        self.base_marks.append((t + dur, "idle", None))
        self.busy_until = max(self.busy_until, t + dur)
        return t + dur

    def torso_move(self, t: float, *, raise_torso: bool) -> float:
        """Raise the torso (crouch parameter −0.25…−0.4 rad) or lower it back, over 2–4 s; returns the end, s."""
        delta = -self.u(0.25, 0.4) if raise_torso else (self.crouch0 - self.crouch) * self.u(0.85, 1.0)
        dur = self.u(2.0, 4.0)
        self.torso.append(_Sub(t, dur, np.array([delta, 0.0, 0.0])))
        self.crouch += delta
        self.busy_until = max(self.busy_until, t + dur)
        return t + dur

    def arms_free(self) -> float:
        """Earliest time both arms have finished every scheduled action, s."""
        return max(track.busy_until for track in self.arms.values())


def _grid_time(t: float) -> float:
    """The gripper-ramp grid time ``(n + 1/2) / 30`` s that follows ``t`` (the next one if ``t`` is on the grid)."""
    return (math.floor(t * _GRIPPER_GRID_HZ - 0.5) + 1.5) / _GRIPPER_GRID_HZ


def _hand_contact(width_mm: float) -> float:
    """Normalised openness at which an object ``width_mm`` wide stops a hand's flexing joints (0.27–0.52)."""
    return _HAND_CONTACT_BASE + _HAND_CONTACT_PER_MM * width_mm


def _nav_direction(delta: FloatArray) -> str:
    """Dominant component of a base displacement (forward m, lateral m, yaw rad) as a direction name."""
    k = int(np.argmax(np.abs(delta) / _NAV_SCALE))
    names = (("forward", "backward"), ("left", "right"), ("turn_left", "turn_right"))[k]
    return names[0] if delta[k] > 0 else names[1]


def _other(arm: Arm) -> Arm:
    return "right" if arm == "left" else "left"


def _side(arm: Arm) -> float:
    return 1.0 if arm == "left" else -1.0


# ---------------------------------------------------------------- composite skills
def _handover(s: _Script, giver: Arm, t: float, obj: str, width_mm: float) -> float:
    """``giver`` (holding ``obj``) brings it to the middle; the other arm takes it (closes before the giver opens).

    Returns the time the receiver may carry the object away, s.
    """
    receiver = _other(giver)
    point = np.array([s.u(0.40, 0.50), s.u(-0.03, 0.03), s.u(-0.12, -0.02)])
    giver_at = point + np.array([0.0, _side(giver) * 0.035, 0.0])
    giver_end = s.move(giver, t, [s.arms[giver].pos + s.up(), giver_at])
    receiver_at = point - np.array([0.0, _side(giver) * 0.035, 0.0])
    pre = receiver_at + np.array([-s.u(0.0, 0.03), -_side(giver) * s.u(0.09, 0.13), s.u(-0.02, 0.02)])
    start = max(t + s.u(0.3, 1.2), s.arms[receiver].busy_until)
    end = s.approach(receiver, start, obj, receiver_at, pre=pre, arrive_after=giver_end + s.u(0.3, 0.8))
    hold = s.close(receiver, end, obj, width_mm)
    let_go = hold + s.u(0.0, 0.3)
    ready = s.open(giver, let_go)
    s.compositions.append(
        CompositionTruth(kind="handover", object=obj, giver=giver, receiver=receiver, start_s=end, end_s=let_go)
    )
    s.retract(giver, ready, obj)
    return ready + s.u(0.3, 1.0)


def _bimanual_grasp_lift(s: _Script, t: float, obj: str) -> tuple[float, FloatArray]:
    """Both arms grasp ``obj`` at its sides and lift (and maybe shift) it together.

    Returns the end of the lift, s, and the common lift displacement (3,), m.
    """
    centre = np.array([s.u(0.42, 0.52), s.u(-0.03, 0.03), s.u(-0.30, -0.22)])
    half = s.u(0.13, 0.19)
    ready = []
    first_grasp = math.inf
    for arm in ARMS:
        grasp = centre + np.array([0.0, _side(arm) * half, 0.0])
        pre = grasp + np.array([-0.02, _side(arm) * s.u(0.08, 0.12), s.u(0.04, 0.08)])
        end = s.approach(arm, max(t + s.u(0.0, 0.4), s.arms[arm].busy_until), obj, grasp, pre=pre)
        first_grasp = min(first_grasp, end)
        ready.append(s.close(arm, end, obj, s.u(35.0, 50.0)))
    s.compositions.append(
        CompositionTruth(kind="bimanual", object=obj, giver=None, receiver=None, start_s=first_grasp, end_s=math.nan)
    )
    lift = s.up(0.15, 0.25)
    shift = np.array([s.u(-0.04, 0.04), s.u(-0.15, 0.15), 0.0])
    deltas = [lift, shift] if np.linalg.norm(shift) >= _LEG_MIN_M else [lift]
    timing = s.plan(deltas)
    start = max(ready) + s.u(0.1, 0.4)
    return max(s.apply(arm, start, deltas, timing) for arm in ARMS), lift


def _bimanual_put_down(s: _Script, t: float, lift: FloatArray) -> float:
    """Both arms lower the shared object by ``lift``, open within 0.3 s of each other, retract; returns the end, s."""
    down = [-lift]
    timing = s.plan(down)
    end = max(s.apply(arm, t, down, timing) for arm in ARMS)
    obj = s.arms["left"].holding
    finish = end
    last_release = end
    for arm in ARMS:
        let_go = end + s.u(0.0, 0.3)
        last_release = max(last_release, let_go)
        finish = max(finish, s.retract(arm, s.open(arm, let_go), obj))
    act = s.compositions[-1]
    s.compositions[-1] = replace(act, end_s=last_release)
    return finish


# ---------------------------------------------------------------- continuous motion (CONTINUOUS_SCENARIOS)
def _creep_direction(legs: Sequence[FloatArray], pts: Sequence[FloatArray], k: int) -> FloatArray:
    """Unit direction of the slow movement through the valley between legs ``k`` and ``k + 1``.

    The part of the next leg's direction across the current one; where the two are (anti)parallel
    (down onto an object and up again), across both, toward the end of the motion: the hand sweeps
    on while it reverses, so its speed never passes through zero.
    """
    uk = legs[k] / np.linalg.norm(legs[k])
    un = legs[k + 1] / np.linalg.norm(legs[k + 1])
    w = un - (un @ uk) * uk
    if np.linalg.norm(w) >= 0.5:
        return np.asarray(w / np.linalg.norm(w))
    for cand in (pts[-1] - pts[k + 1], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        w = cand - (cand @ uk) * uk
        w = w - (w @ un) * un
        if np.linalg.norm(w) > 1e-3 * max(1.0, float(np.linalg.norm(cand))):
            return np.asarray(w / np.linalg.norm(w))
    raise RuntimeError("script bug: no direction across two legs")  # pragma: no cover


def _flow(s: _Script, arm: Arm, t: float, waypoints: Sequence[FloatArray], *, pause: bool) -> tuple[float, list[float]]:
    """Move ``arm`` through ``waypoints`` as one motion unit starting at ``t``, one sub-step (leg) per waypoint.

    Without ``pause``, consecutive legs lie ``_FLOW_DWELL_S`` apart and a slow movement across them
    (two overlapping minimum-jerk submovements along :func:`_creep_direction`, taken off the next
    leg) carries the hand through the gap; its size is tuned on a 4 ms grid so that the speed
    minimum between the legs is ``_FLOW_DIP`` of the lower leg peak. With ``pause``, the hand stops
    ``_FLOW_PAUSE_S`` between legs. Every leg covers at least ``_FLOW_LEG_MIN_M``.

    Returns:
        The end of the motion, s, and its sub-step changes, s: the speed minimum between two legs
        (with ``pause``, the middle of the stop).
    """
    track = s.arms[arm]
    pts = [track.pos, *waypoints]
    legs = [np.asarray(b - a, dtype=np.float64) for a, b in pairwise(pts)]
    if min(float(np.linalg.norm(d)) for d in legs) < _FLOW_LEG_MIN_M - 1e-9:
        raise RuntimeError(f"script bug: a sub-step of the {arm} arm covers less than {_FLOW_LEG_MIN_M} m")
    durs = [s._duration(float(np.linalg.norm(d))) for d in legs]
    gaps = [s.u(*(_FLOW_PAUSE_S if pause else _FLOW_DWELL_S)) for _ in legs[1:]]
    dips = [s.u(*_FLOW_DIP) for _ in gaps]
    spans = [g + s.u(*_FLOW_CREEP_S) for g in gaps]
    starts = np.concatenate(([0.0], np.cumsum(np.add(durs[:-1], gaps))))
    mids = starts[1:] - np.asarray(gaps) / 2
    dirs = [_creep_direction(legs, pts, k) for k in range(len(gaps))]

    def script(amps: Sequence[float]) -> list[_Sub]:
        subs = [_Sub(0.0, durs[0], legs[0])]
        for k, a in enumerate(amps):
            subs.append(_Sub(float(starts[k + 1]), durs[k + 1], legs[k + 1] - a * dirs[k]))
            if a > 0.0:  # two halves 0.6 of their duration apart: their sum dips in the middle (one minimum)
                dc = spans[k] / 1.6
                subs += [_Sub(float(mids[k]) + off - dc / 2, dc, 0.5 * a * dirs[k]) for off in (-0.3 * dc, 0.3 * dc)]
        return subs

    grid = np.arange(0.0, float(starts[-1]) + durs[-1] + 1e-9, 1.0 / _FLOW_GRID_HZ)
    centre = [(grid > a + 0.3 * d) & (grid < a + 0.7 * d) for a, d in zip(starts.tolist(), durs, strict=True)]
    valley = [(grid > starts[k] + 0.5 * durs[k]) & (grid < starts[k + 1] + 0.5 * durs[k + 1]) for k in range(len(gaps))]
    amps = [0.0 if pause else 0.03] * len(gaps)
    ratios = dips
    for _ in range(0 if pause else _FLOW_TUNE_STEPS):
        speed = np.linalg.norm(_profile(script(amps), grid, rate=True), axis=1)
        ratios = [
            float(speed[valley[k]].min() / min(speed[centre[k]].max(), speed[centre[k + 1]].max()))
            for k in range(len(gaps))
        ]
        if max(abs(r - q) for r, q in zip(dips, ratios, strict=True)) <= 1e-3:
            break
        amps = [a * r / q for a, r, q in zip(amps, dips, ratios, strict=True)]
    if max(abs(r - q) for r, q in zip(dips, ratios, strict=True)) > 0.01:
        raise RuntimeError(f"script bug: valley depths {ratios} missed their targets {dips}")  # pragma: no cover
    subs = script(amps)
    if pause:
        bounds = mids.tolist()
    else:
        speed = np.linalg.norm(_profile(subs, grid, rate=True), axis=1)
        bounds = [float(grid[v][np.argmin(speed[v])]) for v in valley]
    end = s.apply(arm, t, [x.delta for x in subs], [(x.start_s, x.duration_s) for x in subs])
    track.substeps += [t + b for b in bounds]
    return end, [t + b for b in bounds]


def _continuous_pick_place(s: _Script, arm: Arm, t: float, obj: str, width_mm: float, *, pause: bool = False) -> float:
    """Pick ``obj`` from the table and place it elsewhere as one motion of six sub-steps; returns its end, s.

    Reach above the object, come down onto it and close while still moving (the close starts in the
    descend → lift valley), lift, carry, lower it onto the place point and open (in the place →
    withdraw valley), withdraw to rest. ``pause``: the hand stops briefly between sub-steps instead.
    """
    track = s.arms[arm]
    grasp = s.table_point(arm)
    place = s.place_point(arm, grasp)
    above = grasp + np.array([s.u(-0.04, 0.0), 0.0, s.u(0.12, 0.16)])
    lifted = grasp + s.up(0.12, 0.18)
    over = place + s.up(0.12, 0.18)
    rest = track.start + s.rng.uniform(-0.015, 0.015, size=3)
    s.mark(arm, t, "approach", obj)
    end, bounds = _flow(s, arm, t, [above, grasp, lifted, over, place, rest], pause=pause)
    s.preshape(arm, t, bounds[0])
    s.close(arm, bounds[1] - s.u(0.45, 0.6), obj, width_mm)
    ready = s.open(arm, bounds[4] - s.u(0.45, 0.6))
    s.mark(arm, ready, "retract", obj)
    s.mark(arm, end, "idle", None)
    s._occupy(arm, end)  # close and open booked the arm only until their own end
    return end


# ---------------------------------------------------------------- scenarios
def _sc_pick_place(s: _Script) -> None:
    s.task, s.objects = "move the cup and the box on the table", ("cup", "box", "table")
    arm = s.pick_arm()
    t = s.pick_place(arm, s.u(1.0, 3.0), "cup", s.u(55.0, 75.0))
    second = _other(arm) if s.rng.random() < 0.7 else arm
    t = s.pick_place(second, t + s.gap(), "box", s.u(60.0, 85.0))
    if s.rng.random() < 0.6:
        s.pick_place(s.pick_arm(), t + s.gap(), "cup", s.u(55.0, 75.0))


def _sc_handover(s: _Script) -> None:
    s.task, s.objects = "pass the cup to the other hand and put it down", ("cup", "table")
    giver = s.pick_arm()
    t = s.u(1.0, 3.0)
    for _ in range(1 + int(s.rng.random() < 0.6)):  # maybe pass it back again
        width = s.u(55.0, 75.0)
        t = s.pick(giver, t, "cup", s.table_point(giver), width)
        t = _handover(s, giver, t + s.u(0.0, 0.5), "cup", width)
        giver = _other(giver)
        t = s.place(giver, t, s.table_point(giver, y=(0.12, 0.34))) + s.gap()


def _sc_bimanual_lift(s: _Script) -> None:
    s.task, s.objects = "lift the box with both hands and put it down", ("box", "table")
    t = s.u(1.0, 3.0)
    for _ in range(2 + int(s.rng.random() < 0.3)):
        end, lift = _bimanual_grasp_lift(s, t, "box")
        t = _bimanual_put_down(s, end + s.u(1.0, 4.0), lift) + s.gap()


def _sc_navigate_then_pick(s: _Script) -> None:
    s.task, s.objects = "drive to the table and move the cup", ("cup", "table")
    t = s.nav(s.u(1.0, 3.0), "forward", arc_rad=s.u(-0.2, 0.2))
    t = s.nav(t + s.u(0.5, 1.5), "turn_left" if s.rng.random() < 0.5 else "turn_right")
    if s.rng.random() < 0.5:
        t = s.nav(t + s.u(0.5, 1.5), "left" if s.rng.random() < 0.5 else "right")
    t = s.pick_place(s.pick_arm(), t + s.gap(), "cup", s.u(55.0, 75.0))
    if s.rng.random() < 0.5:
        s.nav(t + s.gap(), "backward")


def _sc_torso_raise(s: _Script) -> None:
    s.task, s.objects = "put the cup on the shelf, then move the box", ("cup", "box", "shelf", "table")
    arm = s.pick_arm()
    t = s.pick(arm, s.u(1.0, 3.0), "cup", s.table_point(arm), s.u(55.0, 75.0))
    t = s.move(arm, t, [s.arms[arm].pos + s.up(0.10, 0.15)])
    t = s.torso_move(t + s.gap(), raise_torso=True)  # both arms still, one holding the cup
    t = s.place(arm, t + s.gap(), s.place_point(arm, s.arms[arm].pos, x=(0.46, 0.60), z=(-0.16, -0.06)))
    t = s.torso_move(t + s.gap(), raise_torso=False)
    s.pick_place(_other(arm), t + s.gap(), "box", s.u(60.0, 85.0))


def _sc_async_bimanual(s: _Script) -> None:
    s.task, s.objects = "move the cup and the box at the same time", ("cup", "box", "table")
    t = s.u(1.0, 3.0)
    for _ in range(2):
        lead = s.pick_arm()
        end_a = s.pick_place(lead, t, "cup", s.u(55.0, 75.0))
        end_b = s.pick_place(_other(lead), t + s.u(0.6, 2.0), "box", s.u(60.0, 85.0))
        t = max(end_a, end_b) + s.gap()


def _sc_mobile_manipulation(s: _Script) -> None:
    s.task, s.objects = "carry the cup while driving and put it on the tray", ("cup", "tray", "table")
    arm = s.pick_arm()
    other = _other(arm)
    t = s.pick(arm, s.u(1.0, 3.0), "cup", s.table_point(arm), s.u(55.0, 75.0))
    t = s.move(arm, t, [s.arms[arm].pos + s.up(0.10, 0.15)])
    t_nav = t + s.u(0.8, 2.0)
    nav_end = s.nav(t_nav, "forward", arc_rad=s.u(-0.15, 0.15))
    tuck = s.arms[arm].start + np.array([s.u(0.08, 0.12), -_side(arm) * s.u(0.0, 0.04), s.u(0.14, 0.20)])
    s.move(arm, t_nav + s.u(0.5, 1.5), [tuck])  # the arm works while the base drives
    turn_t = nav_end + s.u(0.5, 1.0)
    turn_end = s.nav(turn_t, "turn_left" if s.rng.random() < 0.5 else "turn_right")
    tray = s.table_point(other, y=(0.10, 0.22))
    hold = s.pick(other, turn_t + s.u(0.3, 1.0), "tray", tray, s.u(15.0, 25.0))  # reaches while turning
    hold = s.move(other, hold, [s.arms[other].pos + s.up(0.08, 0.10)])
    on_tray = s.arms[other].pos + np.array([s.u(0.0, 0.04), _side(arm) * s.u(0.10, 0.14), 0.03])
    t = s.place(arm, max(hold, turn_end, s.arms[arm].busy_until) + s.u(0.5, 1.5), on_tray)
    s.place(other, max(t + s.u(0.5, 2.0), s.arms[other].busy_until), s.place_point(other, tray))


def _sc_long_hold(s: _Script) -> None:
    s.task, s.objects = "lift the bottle, hold it up, and put it down", ("bottle", "table")
    arm = s.pick_arm()
    t = s.pick_place(arm, s.u(1.0, 3.0), "bottle", s.u(60.0, 80.0), hold_s=s.u(10.0, 20.0))
    if s.rng.random() < 0.6:
        s.pick_place(_other(arm), t + s.gap(), "bottle", s.u(60.0, 80.0))


def _sc_hesitation(s: _Script) -> None:
    s.task, s.objects = "move the cup and the box", ("cup", "box", "table")
    first = s.pick_arm()
    hesitate = (1 + int(s.rng.random() < 0.4), int(s.rng.random() < 0.5))
    t = s.pick_place(first, s.u(1.0, 3.0), "cup", s.u(55.0, 75.0), hesitate=hesitate)
    s.pick_place(_other(first), t + s.gap(), "box", s.u(60.0, 85.0), hesitate=(1, int(s.rng.random() < 0.5)))


def _sc_tremor_still(s: _Script) -> None:
    s.task, s.objects = "nudge the cup", ("cup", "table")
    arm = s.pick_arm()
    grasp = s.table_point(arm)
    place = s.place_point(arm, grasp, min_shift_m=0.12)
    s.pick_place(arm, s.u(10.0, 15.0), "cup", s.u(55.0, 75.0), grasp=grasp, place=place)
    s.busy_until += s.u(8.0, 13.0)


def _sc_kitchen(s: _Script) -> None:
    s.task = "bring the cup from the counter to the shelf, carry the box to the table, then move the plate"
    s.objects = ("cup", "box", "plate", "counter", "shelf", "table")
    t = s.nav(s.u(2.0, 4.0), "forward")
    t = s.nav(t + s.u(0.8, 1.5), "turn_left")
    giver = s.pick_arm()
    receiver = _other(giver)
    width = s.u(55.0, 75.0)
    t = s.pick(giver, t + s.gap(), "cup", s.table_point(giver), width)
    t = _handover(s, giver, t + s.u(0.2, 0.6), "cup", width)
    t = s.move(receiver, t, [s.arms[receiver].pos + np.array([-0.06, _side(receiver) * 0.06, 0.04])])
    t = s.torso_move(max(t, s.arms_free()) + s.gap(), raise_torso=True)
    t = s.place(receiver, t + s.gap(), s.place_point(receiver, s.arms[receiver].pos, x=(0.46, 0.60), z=(-0.16, -0.06)))
    t = s.torso_move(max(t, s.arms_free()) + s.gap(), raise_torso=False)
    t = s.nav(t + s.gap(), "turn_right")
    t = s.nav(t + s.u(0.8, 1.5), "forward")
    t, lift = _bimanual_grasp_lift(s, t + s.gap(), "box")
    t = s.nav(t + s.u(1.0, 2.0), "left" if s.rng.random() < 0.5 else "right")  # the arms hold the box still
    t = s.nav(t + s.u(0.8, 1.5), "forward")
    t = _bimanual_put_down(s, t + s.u(1.0, 2.5), lift)
    t = s.pick_place(s.pick_arm(), t + s.gap(), "plate", s.u(15.0, 25.0))
    s.nav(t + s.gap(), "backward")


def _sc_missed_grasp(s: _Script) -> None:
    s.task, s.objects = "pick up the cup and put it down elsewhere, then move the box", ("cup", "box", "table")
    arm = s.pick_arm()
    cup = s.table_point(arm)
    beside = cup + np.array([s.u(-0.04, -0.02), _side(arm) * s.u(0.03, 0.05), 0.0])
    t = s.missed_close(arm, s.approach(arm, s.u(1.0, 3.0), "cup", beside), "cup")
    end = s.approach(arm, t, "cup", cup, pre=s.arms[arm].pos + s.up(0.085, 0.11))  # lift clear, onto the cup
    t = s.place(arm, s.close(arm, end, "cup", s.u(55.0, 75.0)), s.place_point(arm, cup))
    if s.rng.random() < 0.5:
        s.pick_place(_other(arm), t + s.gap(), "box", s.u(60.0, 85.0))


def _sc_regrasp(s: _Script) -> None:
    s.task, s.objects = "pick up the bottle, adjust the grip, and put it down", ("bottle", "cup", "table")
    arm = s.pick_arm()
    grasp = s.table_point(arm)
    t = s.pick(arm, s.u(1.0, 3.0), "bottle", grasp, s.u(60.0, 80.0))
    t = s.regrasp(arm, t + s.u(0.3, 0.8))  # the bottle still stands on the table
    t = s.move(arm, t, [s.arms[arm].pos + s.up(0.10, 0.15)])
    if s.rng.random() < 0.5:
        t = s.regrasp(arm, t + s.u(0.5, 1.5))  # lifted and still
    t = s.place(arm, t + s.u(0.3, 1.0), s.place_point(arm, grasp))
    if s.rng.random() < 0.5:
        s.pick_place(_other(arm), t + s.gap(), "cup", s.u(55.0, 75.0))


def _sc_continuous_pick_place(s: _Script) -> None:
    s.task, s.objects = "move the cup, then the box", ("cup", "box", "table")
    arm = s.pick_arm()
    t = _continuous_pick_place(s, arm, s.u(1.0, 3.0), "cup", s.u(55.0, 75.0))
    second = arm if s.rng.random() < 0.5 else _other(arm)
    _continuous_pick_place(s, second, max(t + s.gap(), s.arms[second].busy_until), "box", s.u(60.0, 85.0))


def _sc_continuous_bimanual(s: _Script) -> None:
    s.task, s.objects = "move the cup and the box at the same time", ("cup", "box", "table")
    first = s.pick_arm()
    t = s.u(1.0, 3.0)
    _continuous_pick_place(s, first, t, "cup", s.u(55.0, 75.0))
    _continuous_pick_place(s, _other(first), t + s.u(0.6, 2.0), "box", s.u(60.0, 85.0))


def _sc_hesitation_substeps(s: _Script) -> None:
    s.task, s.objects = "move the cup, then the box", ("cup", "box", "table")
    first = s.pick_arm()
    t = _continuous_pick_place(s, first, s.u(1.0, 3.0), "cup", s.u(55.0, 75.0), pause=True)
    _continuous_pick_place(s, _other(first), t + s.gap(), "box", s.u(60.0, 85.0), pause=True)


_BUILDERS: dict[str, Callable[[_Script], None]] = {
    "pick_place": _sc_pick_place,
    "handover": _sc_handover,
    "bimanual_lift": _sc_bimanual_lift,
    "navigate_then_pick": _sc_navigate_then_pick,
    "torso_raise": _sc_torso_raise,
    "async_bimanual": _sc_async_bimanual,
    "mobile_manipulation": _sc_mobile_manipulation,
    "long_hold": _sc_long_hold,
    "hesitation": _sc_hesitation,
    "tremor_still": _sc_tremor_still,
    "kitchen": _sc_kitchen,
    "missed_grasp": _sc_missed_grasp,
    "regrasp": _sc_regrasp,
    "continuous_pick_place": _sc_continuous_pick_place,
    "continuous_bimanual": _sc_continuous_bimanual,
    "hesitation_substeps": _sc_hesitation_substeps,
}


# ---------------------------------------------------------------- sampling
def _profile(subs: Sequence[_Sub], ts: FloatArray, *, rate: bool = False) -> FloatArray:
    """Sum of minimum-jerk submovements at times ``ts``: (T, 3) displacement, or (T, 3) velocity if ``rate``."""
    out = np.zeros((ts.shape[0], 3))
    for sub in subs:
        u = (ts - sub.start_s) / sub.duration_s
        if rate:
            out += np.outer(minimum_jerk_rate(u) / sub.duration_s, sub.delta)
        else:
            out += np.outer(minimum_jerk(u), sub.delta)
    return out


def _command(ramps: Sequence[_Ramp], ts: FloatArray, start: float = 1.0) -> FloatArray:
    """Gripper command at times ``ts`` (T,): ``start`` before the first ramp, ``v0`` before a ramp, ``v1`` after it."""
    cmd = np.full(ts.shape[0], start, dtype=np.float64)
    for r in ramps:
        after = ts >= r.start_s
        s = smoothstep((ts[after] - r.start_s) / r.duration_s)
        cmd[after] = (1.0 - s) * r.v0 + s * r.v1
    return np.clip(cmd, 0.0, 1.0)


def _gripper_state(track: _ArmTrack, ts: FloatArray, fps: float, rng: np.random.Generator) -> FloatArray:
    """Measured opening (T,) in mm: delayed, lagged command, stopped at the held object's width, noisy."""
    td = ts - _GRIPPER_DELAY_S
    target = _GRIPPER_MAX_MM * _command(track.ramps, td)
    for start, end, width in track.contacts:
        inside = (td >= start) & (td < end)
        target[inside] = np.maximum(target[inside], width)
    alpha = 1.0 - math.exp(-1.0 / (fps * _GRIPPER_LAG_S))
    lagged = lfilter([alpha], [1.0, alpha - 1.0], target, zi=[(1.0 - alpha) * target[0]])[0]
    return np.asarray(np.clip(lagged + rng.normal(0.0, _GRIPPER_NOISE_MM, ts.shape[0]), 0.0, None))


def _hand_signals(
    track: _ArmTrack, model: HandModel, ts: FloatArray, fps: float, rng: np.random.Generator
) -> tuple[FingerSignals, FloatArray, FloatArray]:
    """Per-joint command and measurement of one hand, and their reductions.

    Every flexing joint's normalised openness is the hand command; its measurement is the command
    delayed (50 ms), lagged (0.15 s first order), held at the object's contact opening (with a fixed
    per-joint offset of up to ±0.05) while it holds one, noisy (0.003) and clipped to [0, 1].
    Rotation joints follow their own ramps the same way, never blocked.

    Returns:
        The joints' signals in device units, the normalised command (T,) and the mean measured
        openness of the flexing joints (T,).
    """
    n = ts.shape[0]
    offsets = rng.uniform(-_HAND_FINGER_SPREAD, _HAND_FINGER_SPREAD, size=model.n_joints)
    td = ts - _HAND_DELAY_S
    flex_cmd, flex_late = _command(track.ramps, ts, track.rest), _command(track.ramps, td, track.rest)
    rot_cmd = _command(track.rotation, ts, track.rotation_rest)
    rot_late = _command(track.rotation, td, track.rotation_rest)
    alpha = 1.0 - math.exp(-1.0 / (fps * _HAND_LAG_S))
    command, measured = np.empty((n, model.n_joints)), np.empty((n, model.n_joints))
    openness = np.empty((n, model.n_joints))
    for j, finger in enumerate(model.fingers):
        if finger.role == "flex":
            cmd, target = flex_cmd, flex_late.copy()
            for start, end, width in track.contacts:
                inside = (td >= start) & (td < end)
                target[inside] = np.maximum(target[inside], _hand_contact(width) + offsets[j])
        else:
            cmd, target = rot_cmd, rot_late
        lagged = lfilter([alpha], [1.0, alpha - 1.0], target, zi=[(1.0 - alpha) * target[0]])[0]
        openness[:, j] = np.clip(lagged + rng.normal(0.0, _HAND_NOISE, n), 0.0, 1.0)
        command[:, j] = finger.to_device(cmd)
        measured[:, j] = finger.to_device(openness[:, j])
    state = openness[:, list(model.flex_indices)].mean(axis=1)
    return FingerSignals(hand=model, command=command, measured=measured), flex_cmd, state


def _tremor(rng: np.random.Generator, ts: FloatArray, rms_m: float) -> FloatArray:
    """Band-limited (3–8 Hz) tremor (T, 3) with ``rms_m`` RMS per axis, continuous in time."""
    freq = rng.uniform(*_TREMOR_BAND_HZ, size=(_TREMOR_COMPONENTS, 3))
    phase = rng.uniform(0.0, 2.0 * math.pi, size=(_TREMOR_COMPONENTS, 3))
    weight = rng.rayleigh(1.0, size=(_TREMOR_COMPONENTS, 3))
    amp = weight * rms_m / np.sqrt(0.5 * np.sum(weight**2, axis=0))
    return np.asarray(np.einsum("kj,tkj->tj", amp, np.sin(2.0 * math.pi * freq * ts[:, None, None] + phase)))


def _arm_joints(arm: Arm, shoulder_rel: FloatArray) -> FloatArray:
    """Arm joints (T, 6) rad from the shoulder-relative hand position (T, 3) in the trunk frame, m."""
    d = shoulder_rel * np.array([1.0, _side(arm), 1.0]) - _JOINT_P_REF
    q = _JOINT_Q0 + d @ _JOINT_A.T + (d * d) @ _JOINT_C.T
    return np.asarray(q if arm == "left" else q * _JOINT_MIRROR)


def _merge(intervals: Sequence[tuple[float, float]]) -> tuple[tuple[float, float], ...]:
    """Sorted union of half-open intervals (touching intervals are joined)."""
    out: list[list[float]] = []
    for start, end in sorted(intervals):
        if out and start <= out[-1][1]:
            out[-1][1] = max(out[-1][1], end)
        else:
            out.append([start, end])
    return tuple((a, b) for a, b in out)


def _label_rows(marks: Sequence[tuple[float, str, str | None]], duration: float) -> tuple[LabelInterval, ...]:
    """Contiguous label rows covering ``[0, duration)`` from ``(time, label, target)`` marks (last mark wins)."""
    latest: dict[float, tuple[str, str | None]] = {}
    for t, label, target in sorted(marks, key=lambda m: m[0]):
        latest[t] = (label, target)
    points = [(t, lt) for t, lt in sorted(latest.items()) if t < duration]
    rows: list[LabelInterval] = []
    for i, (t, (label, target)) in enumerate(points):
        end = points[i + 1][0] if i + 1 < len(points) else duration
        if rows and (rows[-1].label, rows[-1].target) == (label, target):
            rows[-1] = LabelInterval(start_s=rows[-1].start_s, end_s=end, label=label, target=target)
        else:
            rows.append(LabelInterval(start_s=t, end_s=end, label=label, target=target))
    return tuple(rows)


def _events(arm: Arm, ramps: Sequence[_Ramp], cmd: FloatArray, ts: FloatArray, fps: float) -> list[GripperEventTruth]:
    """Ground-truth events: the first frame inside each ramp whose command differs from the previous frame's."""
    out = []
    changed = np.concatenate(([False], cmd[1:] != cmd[:-1]))
    for r in ramps:
        window = np.flatnonzero(changed & (ts > r.start_s) & (ts <= r.start_s + r.duration_s + 1e-9))
        if window.size == 0:  # pragma: no cover - fps >= 5 Hz puts a frame inside every ramp
            raise RuntimeError(f"{arm} gripper ramp at {r.start_s:.3f} s has no changing frame at {fps} Hz")
        frame = int(window[0])
        out.append(GripperEventTruth(arm=arm, kind=r.kind, frame=frame, t_s=frame / fps, role=r.role))
    return out


def _possession(
    arm: Arm, track: _ArmTrack, events: Sequence[GripperEventTruth], n_frames: int, fps: float
) -> tuple[PossessionTruth, ...]:
    """Hold intervals of ``arm`` from its scripted possessions; ``events`` are its events in ramp order."""
    out = []
    for held in track.possessions:
        start = events[held.grasp].frame
        end = n_frames if held.release is None else events[held.release].frame
        out.append(
            PossessionTruth(
                arm=arm, target=held.obj, start_frame=start, end_frame=end, start_s=start / fps, end_s=end / fps
            )
        )
    return tuple(out)


def generate(
    scenario: str,
    *,
    seed: int = 0,
    fps: float = 15.0,
    tremor_m: float | None = None,
    noise_m: float = 0.0005,
    episode_index: int = 0,
    hand: HandModel | Mapping[Arm, HandModel] | None = None,
) -> SyntheticEpisode:
    """Generate one scripted episode and its exact ground truth.

    With ``hand``, an arm ends in a dexterous hand instead of a parallel gripper, and the same script
    (the same arm, base and torso motion, the same labels) plays with the hand's behaviour: it rests
    partly open (0.60–0.72), pre-shapes during every reach to a grasp (opens to 0.97–1, wider than at
    rest or after a release), closes with a command of 0–0.15 and is stopped by the object at an
    opening of 0.27–0.52 (wider objects stop it earlier), releases to 0.62–0.72, and at the end of the
    episode relaxes: it closes by 0.28–0.40 on nothing, the measurement following the command. The
    episode's ``{arm}_gripper`` is the hand command (every flexing joint's normalised openness),
    ``{arm}_gripper_state`` the mean measured openness of the flexing joints (both 0 = closed … 1 =
    open), ``{arm}_effector`` is ``hand``; :attr:`SyntheticEpisode.fingers` has the joints in device units.

    Args:
        scenario: one of :data:`SCENARIOS` or :data:`POSSESSION_SCENARIOS`.
        seed: script seed (>= 0); the same seed gives the same continuous motion at every fps.
        fps: frame rate, Hz (>= 5). Gripper ramps are aligned for 10, 15, 20, 30 and 60 Hz (at other
            rates the first frame of a ramp may change by less than 1e-3).
        tremor_m: hand tremor RMS per axis, m; ``None`` uses the scenario default
            (0.002–0.004 m drawn from the seed for ``tremor_still`` and ``hesitation``, else 0).
        noise_m: white measurement noise on end-effector positions (standard deviation), m.
        episode_index: index stored in the episode (output folder name).
        hand: a hand model for both arms, or per arm (arms left out keep a gripper); ``None``: grippers.

    Returns:
        The episode (``episode_id`` ``synthetic:{scenario}:{seed}@{fps:g}Hz``) and its ground truth.

    Raises:
        ConfigError: for an unknown scenario (the message lists the valid names) or an
            out-of-range argument.
    """
    if scenario not in _BUILDERS:
        raise ConfigError(
            f"unknown synthetic scenario {scenario!r}; valid scenarios: "
            f"{', '.join(SCENARIOS + POSSESSION_SCENARIOS + CONTINUOUS_SCENARIOS)}"
        )
    hands = _hands_by_arm(hand)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"synthetic seed must be an integer >= 0, got {seed!r}")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps >= _MIN_FPS):
        raise ConfigError(f"synthetic fps must be a number >= {_MIN_FPS:g} Hz, got {fps!r}")
    for name, value in (("tremor_m", tremor_m), ("noise_m", noise_m)):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"synthetic {name} must be a finite number >= 0 m, got {value!r}")
    seed, fps = int(seed), float(fps)
    # spawn(5) begins with the same three children spawn(3) gave before the effector streams existed
    script_ss, tremor_ss, noise_ss, effector_ss, finger_ss = np.random.SeedSequence(
        [seed, zlib.crc32(scenario.encode())]
    ).spawn(5)
    script = _Script(np.random.default_rng(script_ss), np.random.default_rng(effector_ss), hands=frozenset(hands))
    _BUILDERS[scenario](script)
    script.relax()
    default_tremor = script.u(*_TREMOR_DEFAULT_M) if scenario in _TREMOR_SCENARIOS else 0.0
    tremor = default_tremor if tremor_m is None else float(tremor_m)
    end_s = script.busy_until + script.u(1.5, 3.0)
    n_frames = round(math.ceil(end_s / 0.2 - 1e-9) * 0.2 * fps)
    duration = n_frames / fps
    ts = np.arange(n_frames, dtype=np.float64) / fps
    tremor_rng, noise_rng = np.random.default_rng(tremor_ss), np.random.default_rng(noise_ss)
    finger_rng = np.random.default_rng(finger_ss)

    crouch = script.crouch0 + _profile(script.torso, ts)[:, 0]
    pitch = _TRUNK_PITCH_GAIN * (crouch - _CROUCH_REF)
    torso_q = np.stack([crouch, -2.0 * crouch, crouch + pitch, np.zeros_like(crouch)], axis=1)
    shoulder = _BASE_TO_HIP_M + np.stack(
        [_TRUNK_M * np.sin(pitch), np.zeros_like(pitch), 2.0 * _LEG_LINK_M * np.cos(crouch) + _TRUNK_M * np.cos(pitch)],
        axis=1,
    )
    c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    streams: dict[str, FloatArray] = {}
    events: list[GripperEventTruth] = []
    fingers: dict[str, FingerSignals] = {}
    in_shoulder: dict[str, FloatArray] = {}
    possession: dict[str, tuple[PossessionTruth, ...]] = {}
    for arm in ARMS:
        track = script.arms[arm]
        hand_pos = track.start + _profile(track.subs, ts) + _tremor(tremor_rng, ts, tremor)
        rotated = np.concatenate(
            [c * hand_pos[:, :1] + s * hand_pos[:, 2:], hand_pos[:, 1:2], c * hand_pos[:, 2:] - s * hand_pos[:, :1]],
            axis=1,
        )
        streams[f"{arm}_ee"] = shoulder + rotated + noise_rng.normal(0.0, noise_m, (n_frames, 3))
        in_shoulder[arm] = hand_pos - np.array([0.0, _side(arm) * _SHOULDER_Y_M, 0.0])
        joints = _arm_joints(arm, in_shoulder[arm])
        streams[f"{arm}_arm_q"] = joints + noise_rng.normal(0.0, _JOINT_NOISE_RAD, joints.shape)
        cmd = _command(track.ramps, ts)
        # drawn for hands too, so that every other stream's noise is the same as with grippers
        state = _gripper_state(track, ts, fps, noise_rng)
        if arm in hands:
            fingers[arm], cmd, state = _hand_signals(track, hands[arm], ts, fps, finger_rng)
        streams[f"{arm}_gripper"] = cmd
        streams[f"{arm}_gripper_state"] = state
        arm_events = _events(arm, track.ramps, cmd, ts, fps)
        possession[arm] = _possession(arm, track, arm_events, n_frames, fps)
        events.extend(arm_events)
    base_velocity = _profile(script.base, ts, rate=True) + noise_rng.normal(0.0, 1.0, (n_frames, 3)) * _BASE_NOISE
    torso = torso_q + noise_rng.normal(0.0, _TORSO_NOISE_RAD, torso_q.shape)

    activity: dict[str, tuple[tuple[float, float], ...]] = {arm: _merge(script.arms[arm].units) for arm in ARMS}
    activity["base"] = _merge([(b.start_s, b.start_s + b.duration_s) for b in script.base])
    activity["torso"] = _merge([(b.start_s, b.start_s + b.duration_s) for b in script.torso])
    labels: dict[str, tuple[LabelInterval, ...]] = {arm: _label_rows(script.arms[arm].marks, duration) for arm in ARMS}
    labels["base"] = _label_rows(script.base_marks, duration)
    truth = GroundTruth(
        scenario=scenario,
        seed=seed,
        fps=fps,
        activity=activity,
        events=tuple(sorted(events, key=lambda e: (e.frame, e.arm))),
        labels=labels,
        possession=possession,
        hands={arm: model for arm, model in hands.items()},
        substeps={arm: tuple(sorted(script.arms[arm].substeps)) for arm in ARMS if script.arms[arm].substeps},
        compositions=tuple(sorted(script.compositions, key=lambda c: c.start_s)),
    )
    reference = [
        ReferenceAnnotation(start_s=row.start_s, end_s=row.end_s, text=f"{row.label} {row.target}", level=stream)
        for stream, rows in labels.items()
        for row in rows
        if row.label != "idle"
    ]
    episode = Episode.build(
        episode_id=f"synthetic:{scenario}:{seed}@{fps:g}Hz",
        episode_index=episode_index,
        fps=fps,
        timestamps=ts,
        base_velocity=base_velocity,
        torso=torso,
        task=script.task,
        objects=script.objects,
        reference=sorted(reference, key=lambda r: (r.start_s, r.level)),
        source=f"phaselabel.datasets.synthetic: scenario={scenario} seed={seed} tremor_m={tremor:.4g} "
        f"noise_m={noise_m:g}" + "".join(f" {arm}_hand={m.name}" for arm, m in hands.items()),
        left_effector="hand" if "left" in hands else "gripper",
        right_effector="hand" if "right" in hands else "gripper",
        **streams,  # type: ignore[arg-type]
    )
    return SyntheticEpisode(episode=episode, truth=truth, fingers=fingers, ee_in_shoulder_m=in_shoulder)


def _hands_by_arm(hand: object) -> dict[Arm, HandModel]:
    """The ``hand`` argument of :func:`generate` as a hand model per arm (arms without one absent)."""
    if hand is None:
        return {}
    if isinstance(hand, HandModel):
        return {arm: hand for arm in ARMS}
    if isinstance(hand, Mapping) and all(a in ARMS and isinstance(m, HandModel) for a, m in hand.items()):
        return {arm: hand[arm] for arm in ARMS if arm in hand}
    raise ConfigError(
        f"synthetic hand must be a HandModel, a mapping of 'left'/'right' to HandModel, or None, got {hand!r}"
    )


def benchmark_suite(
    *, seeds: Sequence[int] = (0, 1, 2), fps_values: Sequence[float] = (15.0, 30.0)
) -> list[tuple[str, int, float]]:
    """Every ``(scenario, seed, fps)`` combination, scenario-major, for benchmarks.

    Args:
        seeds: script seeds.
        fps_values: frame rates, Hz.

    Returns:
        ``[(scenario, seed, fps), ...]`` over :data:`SCENARIOS` × ``seeds`` × ``fps_values``.
    """
    return [(sc, int(seed), float(fps)) for sc, seed, fps in product(SCENARIOS, seeds, fps_values)]


def continuous_suite(
    *, seeds: Sequence[int] = (0, 1, 2), fps_values: Sequence[float] = (15.0, 30.0)
) -> list[tuple[str, int, float]]:
    """Every ``(scenario, seed, fps)`` combination of :data:`CONTINUOUS_SCENARIOS`, scenario-major.

    The benchmark of design §2.7 beside :func:`benchmark_suite` (continuous motion and hesitations
    between sub-steps; ground truth split at :attr:`GroundTruth.substeps`).

    Args:
        seeds: script seeds.
        fps_values: frame rates, Hz.

    Returns:
        ``[(scenario, seed, fps), ...]`` over :data:`CONTINUOUS_SCENARIOS` × ``seeds`` × ``fps_values``.
    """
    return [(sc, int(seed), float(fps)) for sc, seed, fps in product(CONTINUOUS_SCENARIOS, seeds, fps_values)]
