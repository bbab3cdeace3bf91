"""Tried as a new user would: `phaselabel label DATASET --out DIR` with no profile and no mapping, on every
joint-only layout written with the names those datasets publish, gives the right arms, hands as grippers and
the true rows (issue: real recordings as they come)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from phaselabel import label
from phaselabel.cli import main
from phaselabel.evaluate.compare import class_accuracy
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.export.streams import read_streams
from phaselabel.testing.joint_layouts import layout_episode, write_joint_dataset

#: layout -> (scenario, arms the layout has, what they end in)
CASES = {
    "g1_inspire": ("pick_place", ("left", "right"), "hand"),
    "arm7_hand10": ("handover", ("left", "right"), "hand"),
    "aloha": ("handover", ("left", "right"), "gripper"),
    "so101": ("pick_place", ("right",), "gripper"),
}


@pytest.mark.slow
@pytest.mark.parametrize("layout", sorted(CASES))
def test_label_with_no_profile_or_mapping_gives_the_true_rows(
    layout: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario, arms, effector = CASES[layout]
    item = layout_episode(layout, scenario, seed=0)
    root = write_joint_dataset([item], tmp_path / "ds", layout=layout, videos=False)
    out = tmp_path / "out"
    assert main(["label", str(root), "--out", str(out), "--executor", "inline", "--no-figures", "-q"]) == 0
    err = capsys.readouterr().err
    assert "guessed" in err  # the guess is printed, with its slices
    phases = json.loads((out / "episode_000000" / "phases.json").read_text())
    assert sorted(phases["arm_signal"]) == sorted(arms)
    doc = read_streams(out / "episode_000000" / "streams.json")
    truth = truth_stream_labels(item.truth)
    ts = np.asarray(item.episode.timestamps)
    recorded = label(item.episode).streams  # the same episode with its end-effector positions recorded
    for arm in arms:
        true_rows = [{"start_s": t.start_s, "end_s": t.end_s, "label": t.label} for t in truth[arm]]
        rows = [r.model_dump() for r in doc.streams[arm]]
        acc = class_accuracy(rows, true_rows, ts)
        ee_rows = [{"start_s": r.start_s, "end_s": r.end_s, "kind": r.kind} for r in recorded[arm]]
        ee_acc = class_accuracy(ee_rows, true_rows, ts)
        # as good as with recorded end-effector poses (handovers are the hardest case either way: 0.87-0.9)
        assert acc is not None and ee_acc is not None and acc >= 0.85 and acc >= ee_acc - 0.03, (
            layout,
            arm,
            acc,
            ee_acc,
        )
        kinds = [r["kind"] for r in rows]
        assert any(t.label == "grasp" for t in truth[arm])  # every case's scenario picks something up
        assert "grasp" in kinds and "release" in kinds, (layout, arm, kinds)
        assert "release" not in kinds[: kinds.index("grasp")], (layout, arm, kinds)  # nothing released before
    if effector == "hand":
        assert "hand" in err
