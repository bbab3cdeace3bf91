"""Dataset joint names to model joint names, per naming convention (no pinocchio needed)."""

from __future__ import annotations

import pytest

from phaselabel.kinematics import JointMatchError, JointPair, match_joints, name_words

# the movable joints of example-robot-data's g1_29dof_with_hand_rev_1_0.urdf (arms, waist, one leg, one hand)
G1_MODEL = [
    "left_hip_pitch_joint",
    "left_knee_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    *[f"{side}_{j}_joint" for side in ("left", "right") for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw")],
    *[f"{side}_{j}_joint" for side in ("left", "right") for j in ("elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")],
    "left_hand_thumb_0_joint",
    "left_hand_index_0_joint",
    "left_hand_index_1_joint",
]
UNITREE_LEFT = [
    "kLeftShoulderPitch",
    "kLeftShoulderRoll",
    "kLeftShoulderYaw",
    "kLeftElbow",
    "kLeftWristRoll",
    "kLeftWristPitch",
    "kLeftWristYaw",
]
UNITREE_HAND = ["kLeftHandPinky", "kLeftHandIndex", "kLeftHandThumbRotation"]
# so100.urdf / so101.urdf in example-robot-data
SO_MODEL = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]
SO_DATASET = [f"{j}.pos" for j in SO_MODEL]
# the SO-100 URDF of the arm's original CAD export
SO_CAD_MODEL = ["Rotation", "Pitch", "Elbow", "Wrist_Pitch", "Wrist_Roll", "Jaw"]
# the Interbotix ViperX 300 S arm that ALOHA uses (one model per arm)
VIPERX_MODEL = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
    "gripper",
    "left_finger",
    "right_finger",
]
ALOHA = [
    f"{side}_{j}"
    for side in ("left", "right")
    for j in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
]


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("kLeftShoulderPitch", ("left", "shoulder", "pitch")),
        ("left_shoulder_pitch_joint", ("left", "shoulder", "pitch")),
        ("left.joint_3.pos", ("left", "joint", "3")),
        ("left_joint03", ("left", "joint", "3")),
        ("shoulder_pan.pos", ("shoulder", "pan")),
        ("Wrist_Pitch", ("wrist", "pitch")),
        ("l_elbow_flex_joint", ("left", "elbow", "flex")),
        ("arm_left_1_joint", ("arm", "left", "1")),
        ("kLeftHandThumbBend", ("left", "hand", "thumb", "bend")),
    ],
)
def test_name_words(name: str, words: tuple[str, ...]) -> None:
    assert name_words(name) == words


def test_unitree_names_match_the_g1_urdf_exactly_and_hand_names_stay_unmatched() -> None:
    match = match_joints([*UNITREE_LEFT, *UNITREE_HAND], G1_MODEL, side="left")
    assert match.pairs == tuple(
        JointPair(d, m, "exact")
        for d, m in zip(
            UNITREE_LEFT,
            [
                "left_shoulder_pitch_joint",
                "left_shoulder_roll_joint",
                "left_shoulder_yaw_joint",
                "left_elbow_joint",
                "left_wrist_roll_joint",
                "left_wrist_pitch_joint",
                "left_wrist_yaw_joint",
            ],
            strict=True,
        )
    )
    assert match.unmatched_dataset == tuple(UNITREE_HAND)  # Inspire fingers are not the model's Dex3 joints
    assert "right_elbow_joint" in match.unmatched_model and "waist_yaw_joint" in match.unmatched_model
    assert match.describe()[0] == "kLeftShoulderPitch -> left_shoulder_pitch_joint (exact)"
    assert match.describe()[-1] == "unmatched dataset joints: kLeftHandPinky, kLeftHandIndex, kLeftHandThumbRotation"


def test_both_arms_of_one_model_match_without_a_side() -> None:
    right = [n.replace("Left", "Right") for n in UNITREE_LEFT]
    match = match_joints([*UNITREE_LEFT, *right], G1_MODEL)
    assert match.as_dict()["kRightWristYaw"] == "right_wrist_yaw_joint"
    assert len(match.pairs) == 14 and match.unmatched_dataset == ()


def test_dotted_vendor_names_match_numbered_joints_with_or_without_arm() -> None:
    dataset = [f"{side}.joint_{i}.pos" for side in ("left", "right") for i in range(1, 4)]
    dataset += ["left_hand.joint_1.pos"]
    plain = match_joints(dataset, [f"{side}_joint{i}" for side in ("left", "right") for i in range(1, 4)])
    assert [(p.dataset, p.model, p.how) for p in plain.pairs[:2]] == [
        ("left.joint_1.pos", "left_joint1", "exact"),
        ("left.joint_2.pos", "left_joint2", "exact"),
    ]
    assert plain.unmatched_dataset == ("left_hand.joint_1.pos",)  # a hand joint is not an arm joint
    with_arm = match_joints(dataset, [f"{side}_arm_joint_{i}" for side in ("left", "right") for i in range(1, 4)])
    assert with_arm.as_dict()["right.joint_3.pos"] == "right_arm_joint_3"
    assert {p.how for p in with_arm.pairs} == {"loose"}
    tiago = match_joints(dataset, [f"arm_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 4)])
    assert tiago.as_dict()["left.joint_2.pos"] == "arm_left_2_joint"


def test_so100_names_match_the_urdf_and_the_cad_names() -> None:
    same = match_joints(SO_DATASET, SO_MODEL, side="right")
    assert same.pairs == tuple(JointPair(f"{m}.pos", m, "exact") for m in SO_MODEL)
    cad = match_joints(SO_DATASET, SO_CAD_MODEL, side="right")
    assert [(p.dataset, p.model, p.how) for p in cad.pairs] == [
        ("shoulder_pan.pos", "Rotation", "synonym"),
        ("shoulder_lift.pos", "Pitch", "synonym"),
        ("elbow_flex.pos", "Elbow", "synonym"),
        ("wrist_flex.pos", "Wrist_Pitch", "synonym"),
        ("wrist_roll.pos", "Wrist_Roll", "exact"),
        ("gripper.pos", "Jaw", "synonym"),
    ]


def test_a_bimanual_rig_of_one_arm_models_matches_each_side_by_dropping_its_side_word() -> None:
    left = match_joints([f"left_{n}" for n in SO_DATASET], SO_MODEL, side="left")
    assert left.as_dict() == {f"left_{m}.pos": m for m in SO_MODEL}
    assert {p.how for p in left.pairs} == {"side"}
    # the other side's names never match a one-arm model for this side
    assert match_joints([f"right_{n}" for n in SO_DATASET], SO_MODEL, side="left").pairs == ()


def test_aloha_names_match_the_viperx_arm_per_side() -> None:
    left = match_joints(ALOHA, VIPERX_MODEL, side="left")
    assert [(p.dataset, p.model) for p in left.pairs] == [
        ("left_waist", "waist"),
        ("left_shoulder", "shoulder"),
        ("left_elbow", "elbow"),
        ("left_forearm_roll", "forearm_roll"),
        ("left_wrist_angle", "wrist_angle"),
        ("left_wrist_rotate", "wrist_rotate"),
        ("left_gripper", "gripper"),
    ]
    assert left.unmatched_dataset == tuple(n for n in ALOHA if n.startswith("right_"))
    assert left.unmatched_model == ("left_finger", "right_finger")
    right = match_joints(ALOHA, VIPERX_MODEL, side="right")
    assert right.as_dict()["right_wrist_angle"] == "wrist_angle"


def test_both_sides_matching_one_arm_model_is_ambiguous_without_a_side() -> None:
    with pytest.raises(
        JointMatchError, match=r"dataset joints 'left_waist', 'right_waist' all match model joint 'waist'"
    ):
        match_joints(ALOHA, VIPERX_MODEL)


def test_a_name_matching_several_model_joints_is_an_error_listing_them() -> None:
    with pytest.raises(
        JointMatchError,
        match=r"'joint_1.pos' matches several model joints by side name '1': 'left_joint1', 'right_joint1'",
    ) as info:
        match_joints(["joint_1.pos"], ["left_joint1", "right_joint1"])
    assert "joints table" in str(info.value)


def test_given_pairs_win_and_the_rest_is_matched() -> None:
    match = match_joints(SO_DATASET, SO_CAD_MODEL, given={"gripper.pos": "Jaw", "wrist_roll.pos": "Wrist_Roll"})
    assert match.pairs[-1] == JointPair("gripper.pos", "Jaw", "given")
    assert match.as_dict()["shoulder_pan.pos"] == "Rotation"
    only = match_joints(SO_DATASET, SO_CAD_MODEL, given={"gripper.pos": "Jaw"}, auto=False)
    assert only.pairs == (JointPair("gripper.pos", "Jaw", "given"),) and len(only.unmatched_dataset) == 5


def test_given_names_must_exist_and_names_must_be_unique() -> None:
    with pytest.raises(JointMatchError, match=r"'Jaws' is not a model joint \(did you mean 'Jaw'\?\)"):
        match_joints(SO_DATASET, SO_CAD_MODEL, given={"gripper.pos": "Jaws"})
    with pytest.raises(JointMatchError, match=r"'grip.pos' is not a dataset joint"):
        match_joints(SO_DATASET, SO_CAD_MODEL, given={"grip.pos": "Jaw"})
    with pytest.raises(JointMatchError, match=r"dataset joint names are not unique: 'a'"):
        match_joints(["a", "b", "a"], SO_MODEL)
    with pytest.raises(JointMatchError, match=r"given for more than one dataset joint"):
        match_joints(SO_DATASET, SO_MODEL, given={"gripper.pos": "gripper", "wrist_roll.pos": "gripper"})
