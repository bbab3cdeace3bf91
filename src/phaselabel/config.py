"""Configuration objects, one per pipeline stage.

Every duration is in seconds and every threshold in SI units (m/s, rad/s) or
in normalised gripper units, never in frames: :func:`frames` converts with the
episode's frame rate, so one config serves 15 Hz and 30 Hz data unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from phaselabel.errors import ConfigError

__all__ = [
    "REPAIR_RULES",
    "AggregateConfig",
    "ConfidenceConfig",
    "EpisodeConfig",
    "EvidenceConfig",
    "FramesConfig",
    "InventoryConfig",
    "KinematicReasonerConfig",
    "LabelConfig",
    "PossessionConfig",
    "ReasonConfig",
    "SegmentConfig",
    "frames",
    "odd_frames",
]


def frames(seconds: float, fps: float, *, minimum: int = 1) -> int:
    """Convert a duration to a frame count, ``round(seconds * fps)``, at least ``minimum``."""
    return max(minimum, round(seconds * fps))


def odd_frames(seconds: float, fps: float, *, minimum: int = 3) -> int:
    """Like :func:`frames` but rounded up to an odd count (filter windows need a centre)."""
    n = frames(seconds, fps, minimum=minimum)
    return n if n % 2 == 1 else n + 1


def _plain(value: object) -> object:
    """A nested config as its ``to_dict()``, any other value unchanged."""
    to_dict = getattr(value, "to_dict", None)
    return to_dict() if callable(to_dict) else value


def _check_positive(obj: object, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if not isinstance(value, (int, float)) or math.isnan(value) or value < 0 or (value == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else "> 0"
            raise ConfigError(f"{type(obj).__name__}.{name} must be a number {bound}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """How episode records are validated and repaired.

    Attributes:
        max_nan_gap_s: longest run of NaN/inf samples (seconds) that is linearly
            interpolated; a longer run is an error. 0 disables interpolation.
        gripper_range_tolerance: how far (normalised units) a gripper command may
            stray outside [0, 1] before it is an error; values within the
            tolerance are clipped.
        timestamp_tolerance_frames: allowed deviation of the timestamps from a
            uniform ``1/fps`` grid, in frames, before a warning names the episode.
    """

    max_nan_gap_s: float = 0.2
    gripper_range_tolerance: float = 0.05
    timestamp_tolerance_frames: float = 0.5

    def __post_init__(self) -> None:
        _check_positive(self, "max_nan_gap_s", "gripper_range_tolerance", "timestamp_tolerance_frames", allow_zero=True)


@dataclass(frozen=True, kw_only=True)
class PossessionConfig:
    """Whether an arm holds something (design §2.3): how a close is judged from command and measured state.

    A close is judged once its closing ramp has ended and ``settle_s`` has passed, on the median of the
    ``judge_window_s`` after that (both cut at the next event). All closures are normalised like the
    command (0 = closed … 1 = open).

    Attributes:
        blocked_margin: the close ended blocked (on an object) when the measured closure stays at least this
            far more open than the command, normalised units, in (0, 1).
        fully_closed_below: a parallel gripper whose measured closure is at or below this closed on nothing,
            normalised units, in [0, 1).
        aperture_margin: a parallel gripper that stopped above ``fully_closed_below`` and at least this far
            more open than the command (but less than ``blocked_margin``) stopped on something thin (aperture
            evidence); one that reached its command is empty, whatever the command (a partial close on
            nothing), normalised units, in [0, ``blocked_margin``].
        settle_s: after the command's closing ramp ends, the measured closure is given this long to catch
            up before it is judged, seconds.
        judge_window_s: the judged closure is the median over this long, seconds (> 0).
        approach_window_s: a close that ends on nothing is a missed grasp when the hand opened for it or the
            arm moved by itself within this long before it (the withdrawal after a release, its first run
            of motion, does not count); otherwise the hand (or gripper) is relaxing, seconds.
        regrasp_within_s: an open while holding, followed within this long by a close that ends on
            something, loosens the grip for a regrasp: the hold goes on, seconds.
        state_range_tolerance: the measured state is compared with the command only when every value lies
            within ``[-tol, 1 + tol]`` (it was normalised with known ends), normalised units.
    """

    blocked_margin: float = 0.1
    fully_closed_below: float = 0.05
    aperture_margin: float = 0.02
    settle_s: float = 0.5
    judge_window_s: float = 0.3
    approach_window_s: float = 1.0
    regrasp_within_s: float = 1.0
    state_range_tolerance: float = 0.05

    def __post_init__(self) -> None:
        _check_positive(self, "judge_window_s")
        _check_positive(self, "settle_s", "approach_window_s", "regrasp_within_s", allow_zero=True)
        _check_positive(self, "state_range_tolerance", allow_zero=True)
        if not (isinstance(self.blocked_margin, (int, float)) and 0 < self.blocked_margin < 1):
            raise ConfigError(f"PossessionConfig.blocked_margin must be in (0, 1), got {self.blocked_margin!r}")
        if not (isinstance(self.fully_closed_below, (int, float)) and 0 <= self.fully_closed_below < 1):
            raise ConfigError(f"PossessionConfig.fully_closed_below must be in [0, 1), got {self.fully_closed_below!r}")
        margin = self.aperture_margin
        if not (isinstance(margin, (int, float)) and 0 <= margin <= self.blocked_margin):
            raise ConfigError(
                f"PossessionConfig.aperture_margin must be in [0, blocked_margin ({self.blocked_margin!r})], "
                f"got {margin!r}"
            )

    def to_dict(self) -> dict[str, object]:
        """All fields as a plain dict (for provenance in output files)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, kw_only=True)
class SegmentConfig:
    """Kinematic segmentation (design §2).

    Attributes:
        sg_window_s: Savitzky–Golay smoothing window, seconds (rounded up to an odd frame count).
        sg_order: Savitzky–Golay polynomial order.
        ma_window_s: centred moving-average window applied to the velocity, seconds.
        arm_theta_mps: per-axis end-effector speed threshold, m/s.
        arm_joint_theta_radps: per-joint speed threshold used when an arm has no
            end-effector pose and its joints are the activity signal, rad/s (joint units/s).
        base_linear_theta_mps: forward and lateral base speed threshold, m/s.
        base_yaw_theta_radps: base yaw-rate threshold, rad/s.
        bridge_max_gap_s: inactive interruptions strictly shorter than this between two
            compatible active segments are bridged, seconds.
        refine_boundaries: grow active segments outward while the smoothed speed stays above
            ``refine_ratio`` times the threshold (design §2.1 boundary refinement).
        refine_ratio: lower hysteresis threshold as a fraction of the activity threshold.
        split_valleys: split an arm's continuous motion at pronounced speed valleys (design §2.7).
        split_turns: split an arm's continuous motion where its direction signature turns and holds
            (design §2.7).
        valley_depth_ratio: a valley's minimum speed must be at most this fraction of the lower of its two
            neighbouring peaks, in (0, 1].
        valley_hold_ratio: where a valley's hysteresis level lies between its minimum (0) and its lower
            peak (1), in (0, 1); 0.5 measures the valley's width at half its depth.
        valley_min_s: the speed stays below the hysteresis level at least this long around a valley's
            minimum, seconds.
        valley_peak_ratio: each of a valley's neighbouring peaks is at least this many times the activity
            threshold (a real motion on both sides, so tremor never splits), ratio >= 1.
        valley_min_turn_deg: a valley splits only where the direction of motion turns across it by at least
            this, degrees in [0, 180] (0: no test); a slowdown that goes on the same way is a hesitation
            inside one movement.
        valley_max_pause_s: pauses (inactive runs) strictly shorter than this lie inside one motion region and
            may be a valley (a hesitation); longer ones are stops, seconds.
        turn_min_s: a direction turn splits when the signatures before and after it each hold at least this
            long, seconds.
        torso_theta_radps: torso joint-speed norm above which the torso is active, rad/s.
        arm_still_theta_radps: arm joint-speed norm below which an arm is not moving by
            itself (torso-only test), rad/s.
        torso_fragment_s: arm activity left over next to a torso-only run after the
            torso-carried motion is removed, shorter than this, is dropped too, seconds.
        gripper_min_change: smallest monotone change of the normalised gripper command
            that counts as a close or open event.
        gripper_deadband: per-frame command changes at or below this are treated as no
            change (normalised units).
        gripper_onset_tolerance: a closing/opening run starts at the first frame after the command
            last lay within this of its previous extreme (normalised units); absorbs plateau tremor.
        min_phase_s: minimum phase duration after shaping, seconds.
        possession: how each close is judged (on an object or not) for the possession tracks (design §2.3).
    """

    sg_window_s: float = 0.6
    sg_order: int = 2
    ma_window_s: float = 0.3
    arm_theta_mps: float = 0.03
    arm_joint_theta_radps: float = 0.05
    base_linear_theta_mps: float = 0.05
    base_yaw_theta_radps: float = 0.10
    bridge_max_gap_s: float = 0.4
    refine_boundaries: bool = True
    refine_ratio: float = 0.3
    split_valleys: bool = True
    split_turns: bool = False
    valley_depth_ratio: float = 0.5
    valley_hold_ratio: float = 0.5
    valley_min_s: float = 0.6
    valley_peak_ratio: float = 2.0
    valley_min_turn_deg: float = 20.0
    valley_max_pause_s: float = 0.55
    turn_min_s: float = 0.5
    torso_theta_radps: float = 0.05
    arm_still_theta_radps: float = 0.05
    torso_fragment_s: float = 0.4
    gripper_min_change: float = 0.2
    gripper_deadband: float = 1e-3
    gripper_onset_tolerance: float = 0.05
    min_phase_s: float = 1.0
    possession: PossessionConfig = field(default_factory=PossessionConfig)

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "sg_window_s",
            "ma_window_s",
            "arm_theta_mps",
            "arm_joint_theta_radps",
            "base_linear_theta_mps",
            "base_yaw_theta_radps",
            "torso_theta_radps",
            "arm_still_theta_radps",
            "gripper_min_change",
        )
        _check_positive(
            self, "bridge_max_gap_s", "torso_fragment_s", "gripper_deadband", "min_phase_s", allow_zero=True
        )
        if not isinstance(self.sg_order, int) or self.sg_order < 1:
            raise ConfigError(f"SegmentConfig.sg_order must be an integer >= 1, got {self.sg_order!r}")
        if not 0 < self.refine_ratio <= 1:
            raise ConfigError(f"SegmentConfig.refine_ratio must be in (0, 1], got {self.refine_ratio!r}")
        self._check_splitting()
        if not self.gripper_deadband <= self.gripper_onset_tolerance < self.gripper_min_change:
            raise ConfigError(
                f"SegmentConfig.gripper_onset_tolerance ({self.gripper_onset_tolerance!r}) must lie in "
                f"[gripper_deadband, gripper_min_change) = [{self.gripper_deadband!r}, {self.gripper_min_change!r})"
            )
        if self.gripper_deadband >= self.gripper_min_change:
            raise ConfigError(
                f"SegmentConfig.gripper_deadband ({self.gripper_deadband!r}) must be smaller than "
                f"gripper_min_change ({self.gripper_min_change!r})"
            )
        if not isinstance(self.possession, PossessionConfig):
            raise ConfigError(
                f"SegmentConfig.possession must be a PossessionConfig, got {type(self.possession).__name__}"
            )

    def _check_splitting(self) -> None:
        """Validate the design §2.7 fields (valley and turn splitting)."""
        for name in ("split_valleys", "split_turns"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"SegmentConfig.{name} must be True or False, got {getattr(self, name)!r}")
        _check_positive(self, "valley_min_s", "valley_max_pause_s", "turn_min_s", allow_zero=True)
        depth, hold = self.valley_depth_ratio, self.valley_hold_ratio
        if not (isinstance(depth, (int, float)) and 0 < depth <= 1):
            raise ConfigError(f"SegmentConfig.valley_depth_ratio must be in (0, 1], got {depth!r}")
        if not (isinstance(hold, (int, float)) and 0 < hold < 1):
            raise ConfigError(f"SegmentConfig.valley_hold_ratio must be in (0, 1), got {hold!r}")
        turn = self.valley_min_turn_deg
        if not (isinstance(turn, (int, float)) and 0 <= turn <= 180):
            raise ConfigError(f"SegmentConfig.valley_min_turn_deg must be in [0, 180] degrees, got {turn!r}")
        peak = self.valley_peak_ratio
        if not (isinstance(peak, (int, float)) and math.isfinite(peak) and peak >= 1):
            raise ConfigError(f"SegmentConfig.valley_peak_ratio must be a finite number >= 1, got {peak!r}")

    def to_dict(self) -> dict[str, object]:
        """All fields as a plain dict (for provenance in output files); nested configs as dicts too."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True, kw_only=True)
class FramesConfig:
    """Camera frames for the reasoner (design §3): time points per phase and the pictures.

    A picture holds the views of the cameras the episode has, in the order [left wrist | head |
    right wrist]; each view is scaled (aspect kept) to its height below. At the defaults a 640x480
    head view is 597x448 px, barely downscaled so that names printed on objects stay legible, and a
    wrist view 299x224 px (README "Describing each phase": image tokens per picture).

    Attributes:
        step_s: one time point per this many seconds of phase.
        min_points: fewest time points per phase (start and end).
        max_points: most time points per phase.
        head_height_px: height of the head camera's view in a picture, pixels.
        wrist_height_px: height of each wrist camera's view in a picture, pixels.
        jpeg_quality: JPEG quality of the encoded picture, 1–95.
        tolerance_frames: a decoded frame matches a requested time within this many frame periods.
    """

    step_s: float = 1.5
    min_points: int = 2
    max_points: int = 6
    head_height_px: int = 448
    wrist_height_px: int = 224
    jpeg_quality: int = 85
    tolerance_frames: float = 0.5

    def __post_init__(self) -> None:
        _check_positive(self, "step_s", "tolerance_frames")
        if not (isinstance(self.min_points, int) and self.min_points >= 1):
            raise ConfigError(f"FramesConfig.min_points must be an integer >= 1, got {self.min_points!r}")
        if not (isinstance(self.max_points, int) and self.max_points >= self.min_points):
            raise ConfigError(
                f"FramesConfig.max_points must be an integer >= min_points ({self.min_points}), got {self.max_points!r}"
            )
        for name in ("head_height_px", "wrist_height_px"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 16):
                raise ConfigError(f"FramesConfig.{name} must be an integer >= 16, got {value!r}")
        if not (isinstance(self.jpeg_quality, int) and 1 <= self.jpeg_quality <= 95):
            raise ConfigError(f"FramesConfig.jpeg_quality must be an integer in 1..95, got {self.jpeg_quality!r}")


@dataclass(frozen=True, kw_only=True)
class EvidenceConfig:
    """Kinematic evidence per phase (design §3), for the prompt and for the offline reasoner.

    Attributes:
        gripper_closed_below: a normalised gripper command (0 = closed … 1 = open) below this counts
            as closed at a phase's first and last frame, normalised units, in (0, 1].
    """

    gripper_closed_below: float = 0.5

    def __post_init__(self) -> None:
        value = self.gripper_closed_below
        if not isinstance(value, (int, float)) or not 0 < value <= 1:
            raise ConfigError(f"EvidenceConfig.gripper_closed_below must be in (0, 1], got {value!r}")


@dataclass(frozen=True, kw_only=True)
class KinematicReasonerConfig:
    """Thresholds of the offline kinematic reasoner (design §3 backend 2).

    Attributes:
        motion_evidence_m: smallest change of the distance to where the gripper next closes (or last
            opened) that counts as approaching (or retracting), m.
        same_object_window_s: both grippers closing in one phase at most this far apart count as one
            bimanual grasp, seconds.
        rigid_tolerance_m: two holding hands whose net displacements over a phase differ by at most
            this moved one object together, m.
        rigid_min_move_m: ... provided each hand moved at least this far, m.
        motion_evidence_rad: the same as ``motion_evidence_m`` for an arm recorded as joints only: the
            change of the joint-space distance (Euclidean norm over the arm's joints) to the joint
            configuration where the gripper next closes (or last opened), rad.
    """

    motion_evidence_m: float = 0.02
    same_object_window_s: float = 1.0
    rigid_tolerance_m: float = 0.02
    rigid_min_move_m: float = 0.05
    motion_evidence_rad: float = 0.05

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "motion_evidence_m",
            "same_object_window_s",
            "rigid_tolerance_m",
            "rigid_min_move_m",
            "motion_evidence_rad",
            allow_zero=True,
        )


@dataclass(frozen=True, kw_only=True)
class InventoryConfig:
    """The one inventory call per episode without an object list (design §3, :mod:`phaselabel.reason.inventory`).

    Attributes:
        head_points: head-camera pictures sent with the call, evenly spaced from the episode's first to its
            last frame and sized like a phase's head view (:class:`FramesConfig`), integer >= 1.
        max_objects: most object names the answer may list (the schema's ``maxItems``; a longer list is asked
            again, and the task-text fallback keeps its first this many nouns), integer >= 1.
    """

    head_points: int = 4
    max_objects: int = 12

    def __post_init__(self) -> None:
        for name in ("head_points", "max_objects"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"InventoryConfig.{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class ReasonConfig:
    """Phase-localised reasoning (design §3): generation, reliability, concurrency and cost.

    Attributes:
        temperature: sampling temperature sent to the model.
        seed: sampling seed sent to the model (None: not sent).
        max_tokens: most tokens a reply may have.
        timeout_s: per-request timeout, seconds.
        max_retries: retries after a 429, 5xx, timeout or connection error (then the phase falls back).
        backoff_base_s: first retry delay, seconds; doubles per retry, with full jitter.
        backoff_max_s: longest retry delay, seconds (a server's Retry-After is honoured up to this).
        reask_on_invalid: times an answer that breaks the schema is asked again with the error.
        max_in_flight: most requests in flight at once, over all episodes.
        requests_per_minute: most requests started per minute, over all workers (0: no limit).
        price_in_per_mtok: price of a million input tokens, for the cost estimate (currency units).
        price_out_per_mtok: price of a million output tokens.
        evidence: how the kinematic evidence of each phase is read from the signals.
        kinematic: thresholds of the offline kinematic reasoner (also the fallback answer).
        inventory: the inventory call of an episode without an object list (pictures, most names).
        samples: answers asked per phase (K >= 1). With K > 1 each phase is asked K times at
            ``sample_temperature`` (sample k sends seed ``seed + k`` and has its own cache entry) and the
            answers are majority-voted per field (:mod:`phaselabel.reason.vote`); the shares feed the row
            confidence (design §5.1). The offline kinematic reasoner is deterministic and answers once.
        sample_temperature: sampling temperature of each of K > 1 samples (> 0); with K = 1, ``temperature``
            applies.
    """

    temperature: float = 0.0
    seed: int | None = 0
    max_tokens: int = 700
    timeout_s: float = 60.0
    max_retries: int = 4
    backoff_base_s: float = 1.0
    backoff_max_s: float = 30.0
    reask_on_invalid: int = 1
    max_in_flight: int = 4
    requests_per_minute: float = 0.0
    price_in_per_mtok: float = 0.0
    price_out_per_mtok: float = 0.0
    evidence: EvidenceConfig = field(default_factory=EvidenceConfig)
    kinematic: KinematicReasonerConfig = field(default_factory=KinematicReasonerConfig)
    inventory: InventoryConfig = field(default_factory=InventoryConfig)
    samples: int = 1
    sample_temperature: float = 0.7

    @property
    def answer_temperature(self) -> float:
        """The temperature sent with every answer: ``temperature`` for one sample, ``sample_temperature`` for K > 1."""
        return self.temperature if self.samples == 1 else self.sample_temperature

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ConfigError(f"ReasonConfig.samples must be an integer >= 1, got {self.samples!r}")
        _check_positive(self, "sample_temperature")
        _check_positive(
            self,
            "temperature",
            "backoff_base_s",
            "backoff_max_s",
            "requests_per_minute",
            "price_in_per_mtok",
            "price_out_per_mtok",
            allow_zero=True,
        )
        _check_positive(self, "timeout_s", "max_tokens", "max_in_flight")
        for name in ("max_retries", "reask_on_invalid", "max_in_flight", "max_tokens"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                raise ConfigError(f"ReasonConfig.{name} must be an integer >= 0, got {value!r}")
        for name, kind in (
            ("evidence", EvidenceConfig),
            ("kinematic", KinematicReasonerConfig),
            ("inventory", InventoryConfig),
        ):
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ConfigError(f"ReasonConfig.{name} must be a {kind.__name__}, got {type(value).__name__}")


@dataclass(frozen=True, kw_only=True)
class AggregateConfig:
    """Within-stream aggregation (design §4) and the one step we add before it.

    A kinematic phase of a moving arm often spans a whole pick or place: the arm pauses for less
    than the minimum phase duration while the gripper closes or opens, so shaping (design §2.5)
    folds the pause into the motion around it, and one answer would have to describe reaching,
    grasping and carrying at once. The gripper events inside such a phase are kinematic facts, so
    by default the arm's row is cut at them before merging: the piece before a close event is an
    approach, the close and the next ``grasp_settle_s`` a grasp (``ACQUIRE``), what follows while
    the object is held a hold, and an open event starts a release (``RELEASE``) that absorbs the
    withdrawal as usual. The pieces keep the phase's id, object and description; each records
    ``split:gripper-event`` in its provenance.

    The cut also applies to phases in which the arm is still (design §4.1): in a handover both arms stand
    while the receiver closes and the giver opens, and the giver holds until its own open event, the
    receiver grasps from its close on (``split_still_phases``).

    Attributes:
        split_at_events: cut the rows of arm-active phases at this arm's gripper events.
        split_still_phases: also cut the rows of phases in which this arm is still (with ``split_at_events``).
        grasp_settle_s: how long after a close event the grasp row lasts (the gripper closing on
            the object and settling), seconds.
        min_piece_s: no cut is made that would leave a piece shorter than this, seconds.
        end_at_own_activity: end an arm's approach/retract/release rows where that arm itself stops moving, and
            start its approach/retract/grasp rows where it starts (the rest of a phase the other arm still moves
            in becomes idle, or hold while something is held).
        compose_arms: name each held object once across both arms, pair the holds both arms share, mark
            handover and bimanual rows and run the consistency check (design §4.1,
            :mod:`phaselabel.aggregate.compose`).
        bimanual_start_s: two holds of one object whose starts are at most this far apart, seconds, and whose
            ends are at most ``bimanual_end_s`` apart, are one bimanual act.
        bimanual_end_s: see ``bimanual_start_s``, seconds.
        handover_gap_s: a left and a right hold of one object are paired when they overlap or the second
            starts at most this long after the first ends (a handover without an overlap, flagged), seconds.
        handover_max_overlap_s: the longest both-holding overlap of a handover, seconds (longer, both arms
            work on the object side by side).
    """

    split_at_events: bool = True
    split_still_phases: bool = True
    grasp_settle_s: float = 0.6
    min_piece_s: float = 0.4
    end_at_own_activity: bool = True
    compose_arms: bool = True
    bimanual_start_s: float = 2.5
    bimanual_end_s: float = 1.0
    handover_gap_s: float = 1.0
    handover_max_overlap_s: float = 3.0

    def __post_init__(self) -> None:
        _check_positive(self, "grasp_settle_s", "min_piece_s", "bimanual_start_s", "bimanual_end_s")
        _check_positive(self, "handover_gap_s", "handover_max_overlap_s")

    def to_dict(self) -> dict[str, object]:
        """All fields as a plain dict (for provenance in output files)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Provenance entries (or their prefixes before ``:``) that mark a rule overriding the model's answer.
REPAIR_RULES: tuple[str, ...] = (
    "R1",
    "R2",
    "R3",
    "R4",
    "possession:missed-grasp",
    "possession:relax",
    "possession:grasp-of-nothing",
    "possession:release-of-nothing",
    "possession:hold-of-nothing",
    "lexicon:unknown",
    "consistency:name-change",
    "consistency:two-names",
    "consistency:synonym",
    "consistency:grasp-while-holding",
    "consistency:idle-while-holding",
)


@dataclass(frozen=True, kw_only=True)
class ConfidenceConfig:
    """Per-row confidence (design §5.1): one product of factors in (0, 1], each for one kind of doubt.

    ``confidence = a ** sample_exponent * kinematics_factor ** n_kinematics * repair_factor ** n_repairs
    * fallback_factor ** [a phase fell back] * flag_factor ** n_flags * s``, where ``a`` is the lowest
    share of samples agreeing with the voted value over the row's phases and its stream's fields (1 without
    samples), ``n_*`` count the distinct contradictions with the kinematic evidence, repair rules and review
    flags of the row, and ``s = short_floor + (1 - short_floor) * min(1, duration / short_row_s)``.

    Attributes:
        sample_exponent: exponent on the sample agreement ``a``, unitless, >= 0. The square root (0.5) makes one
            dissenting sample of three (0.816) about as doubtful as one repair (0.8) and a lone answer of three
            (0.577) about as doubtful as one kinematic contradiction (0.5); in the scripted-noise study
            (``bench/confidence.py``) 1.0 ranked right rows with a 2/3 vote below repaired wrong ones (wrong
            objects only: 58 % of the wrong rows in the least confident 20 %, against 69 % at 0.5). 0: samples do
            not count.
        kinematics_factor: multiplied once per contradiction between the row and the kinematic evidence (a grasp
            without a close, a hold of nothing, an approach of a still arm, …), in (0, 1].
        repair_factor: multiplied once per rule of ``repair_rules`` that changed the row, in (0, 1].
        fallback_factor: multiplied once when a phase of the row fell back to the kinematic answer
            (``vl_failed``), in (0, 1].
        flag_factor: multiplied once per review flag of the consistency check, in (0, 1].
        short_row_s: rows shorter than this are doubted, the more the shorter, seconds (> 0).
        short_floor: the factor of a row of zero length, growing linearly to 1 at ``short_row_s``, in (0, 1].
        held_fraction: a hold row contradicts the possession track when the track holds something in less than
            this fraction of its frames; an idle row when it holds something in at least this fraction, in (0, 1].
        moving_fraction: an approach or retract row (a navigate or turn row of the base) contradicts the
            activity when the arm (base) moves in less than this fraction of its frames, in (0, 1].
        idle_moving_fraction: an idle row contradicts the activity when the arm (base) moves in more than this
            fraction of its frames, in (0, 1].
        repair_rules: provenance entries (an entry also matches as the prefix before a ``:``, ``R4`` matches
            ``R4:hold``) that count as repairs.
    """

    sample_exponent: float = 0.5
    kinematics_factor: float = 0.5
    repair_factor: float = 0.8
    fallback_factor: float = 0.5
    flag_factor: float = 0.6
    short_row_s: float = 1.0
    short_floor: float = 0.5
    held_fraction: float = 0.5
    moving_fraction: float = 0.2
    idle_moving_fraction: float = 0.5
    repair_rules: tuple[str, ...] = REPAIR_RULES

    def __post_init__(self) -> None:
        _check_positive(self, "sample_exponent", allow_zero=True)
        _check_positive(self, "short_row_s")
        for name in (
            "kinematics_factor",
            "repair_factor",
            "fallback_factor",
            "flag_factor",
            "short_floor",
            "held_fraction",
            "moving_fraction",
            "idle_moving_fraction",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1:
                raise ConfigError(f"ConfidenceConfig.{name} must be in (0, 1], got {value!r}")
        if not isinstance(self.repair_rules, tuple) or not all(isinstance(r, str) and r for r in self.repair_rules):
            raise ConfigError(
                f"ConfidenceConfig.repair_rules must be a tuple of non-empty strings, got {self.repair_rules!r}"
            )

    def to_dict(self) -> dict[str, object]:
        """All fields as a plain dict (for provenance in output files)."""
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v for f in fields(self)}


@dataclass(frozen=True, kw_only=True)
class LabelConfig:
    """Every setting of one ``label`` job (segment → reason → aggregate), grouped by stage.

    Attributes:
        episode: validation and repair of the episode record.
        segment: kinematic segmentation.
        frames: time points and image size of the pictures each phase is reasoned on.
        reason: generation, reliability, request limits and prices of the model calls.
        aggregate: within-stream aggregation.
        confidence: the per-row confidence's weights and thresholds (design §5.1).
    """

    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    frames: FramesConfig = field(default_factory=FramesConfig)
    reason: ReasonConfig = field(default_factory=ReasonConfig)
    aggregate: AggregateConfig = field(default_factory=AggregateConfig)
    confidence: ConfidenceConfig = field(default_factory=ConfidenceConfig)

    def __post_init__(self) -> None:
        for name, kind in (
            ("episode", EpisodeConfig),
            ("segment", SegmentConfig),
            ("frames", FramesConfig),
            ("reason", ReasonConfig),
            ("aggregate", AggregateConfig),
            ("confidence", ConfidenceConfig),
        ):
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ConfigError(f"LabelConfig.{name} must be a {kind.__name__}, got {type(value).__name__}")
