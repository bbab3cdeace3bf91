"""review-export --labels --corrected: the corrections log replayed into corrected labels (streams.json, tables,
ELAN, LeRobot write-back) with exact rows, provenance and the documented choice between reviewers."""

from __future__ import annotations

import copy
import csv
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from phaselabel.cli import main
from support.review_study import correct, inner_row, make_study


def test_corrected_labels_have_exact_rows_provenance_and_the_winning_reviewer(
    labelled, labels_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:  # type: ignore[no-untyped-def]
    db = tmp_path / "review.sqlite"
    study = make_study(labels_copy, db)
    fps0 = study.original(0).fps
    # episode 0: ann moves the end of a left row and renames its object; bob never touches episode 0
    clip0, k0, r0 = inner_row(study, 0, "left", min_frames=12)
    new_end = r0["end_frame"] - 4
    correct(study, "ann", clip0, "left", k0, "move_end", frame=new_end)
    correct(study, "ann", clip0, "left", k0, "set", object="red cup")
    correct(study, "ann", clip0, "left", k0, "split", frame=r0["start_frame"] + 6)
    correct(study, "ann", clip0, "left", None, "undo", target=study.corrected("ann", 0).done[-1])
    # episode 1: ann and bob disagree on a left row's object -> cat (the third) decides; bob marks a right row
    clip1, k1, r1 = inner_row(study, 1, "left", min_frames=12)
    correct(study, "ann", clip1, "left", k1, "set", object="mug")
    assert study.conflicts() == []
    out = correct(study, "bob", clip1, "left", k1, "set", object="bowl")
    assert [(c["clip_id"], c["stream"], c["assigned_to"]) for c in out["conflicts"]] == [(clip1, "left", "cat")]
    study.save_answers("cat", clip1, {}, client_id="seen")  # cat has opened the clip: cat's rows decide
    correct(study, "cat", clip1, "left", k1, "set", kind="hold", verb="hold", object="plate")
    correct(study, "bob", clip1, "right", 0, "mark", flag="wrong")
    study.close()

    out_dir = tmp_path / "corrected"
    dest = tmp_path / "copy"
    code = main(
        [
            "review-export",
            str(db),
            "--labels",
            str(labels_copy),
            "--corrected",
            str(out_dir),
            "--dataset",
            str(labelled.dataset),
            "--profile",
            "galaxea",
            "--write-back",
            str(dest),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "corrected labels of 2 episode(s), 3 changed row(s)" in printed
    assert "episode 0: left by ann" in printed and "episode 1: left by cat, right by bob" in printed

    # episode 0: exactly the two rows around the moved edge changed, with ann's provenance
    original0 = json.loads((labels_copy / "episode_000000" / "streams.json").read_text())
    doc0 = json.loads((out_dir / "episode_000000" / "streams.json").read_text())
    want = copy.deepcopy(original0["streams"]["left"])
    events = sorted((e for r in want[k0 : k0 + 2] for e in r["gripper_events"]), key=lambda e: e["frame"])
    want[k0].update(
        end_frame=new_end,
        end_s=round(new_end / fps0, 6),
        object="red cup",
        gripper_events=[e for e in events if e["frame"] < new_end],
        provenance=[*want[k0]["provenance"], "human:ann"],
    )
    want[k0 + 1].update(
        start_frame=new_end,
        start_s=round(new_end / fps0, 6),
        gripper_events=[e for e in events if e["frame"] >= new_end],
        provenance=[*want[k0 + 1]["provenance"], "human:ann"],
    )
    assert doc0["streams"]["left"] == want
    assert doc0["streams"]["right"] == original0["streams"]["right"]
    assert doc0["streams"]["base"] == original0["streams"]["base"]
    assert doc0["correction"]["tool"] == "review" and "third reviewer" in doc0["correction"]["rule"]
    assert doc0["correction"]["streams"] == {
        "left": {"reviewer": "ann", "rule": "latest", "changed": [k0, k0 + 1], "flagged": []}
    }
    # every other field of the file is kept
    assert {k: v for k, v in doc0.items() if k not in ("streams", "correction")} == {
        k: v for k, v in original0.items() if k != "streams"
    }

    # episode 1: cat's row on the left (the third reviewer), bob's mark on the right
    original1 = json.loads((labels_copy / "episode_000001" / "streams.json").read_text())
    doc1 = json.loads((out_dir / "episode_000001" / "streams.json").read_text())
    want1 = copy.deepcopy(original1["streams"]["left"])
    want1[k1].update(
        kind="hold", verb="hold", verbs=["hold"], object="plate", provenance=[*r1["provenance"], "human:cat"]
    )
    assert doc1["streams"]["left"] == want1
    right = copy.deepcopy(original1["streams"]["right"])
    right[0]["review_flag"] = "wrong"
    assert doc1["streams"]["right"] == right  # a mark alone changes no label and adds no provenance
    assert doc1["correction"]["streams"] == {
        "left": {"reviewer": "cat", "rule": "third", "changed": [k1], "flagged": []},
        "right": {"reviewer": "bob", "rule": "latest", "changed": [], "flagged": [0]},
    }

    # tables: every row of both corrected episodes, the changed ones with the human provenance
    lines = [json.loads(x) for x in (out_dir / "labels.jsonl").read_text().splitlines()]
    n_rows = sum(len(rs) for d in (doc0, doc1) for rs in d["streams"].values())
    assert len(lines) == n_rows and sorted({d["episode_index"] for d in lines}) == [0, 1]
    assert sorted(
        (d["episode_index"], d["stream"], d["object"]) for d in lines if d["provenance"][-1].startswith("human:")
    ) == sorted([(0, "left", "red cup"), (0, "left", want[k0 + 1]["object"]), (1, "left", "plate")])
    marked = [(d["episode_index"], d["stream"], d["start_frame"]) for d in lines if d.get("review_flag") == "wrong"]
    assert marked == [(1, "right", 0)]
    with (out_dir / "labels.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == n_rows
    # the reviewer's mark in the CSV too (review_flag, empty for every unmarked row)
    assert [
        (r["episode_index"], r["stream"], r["start_frame"], r["review_flag"]) for r in table if r["review_flag"]
    ] == [("1", "right", "0", "wrong")]
    assert sum(r["review_flag"] == "" for r in table) == n_rows - 1
    human = [r for r in table if "human:" in r["provenance"]]
    assert sorted((r["episode_index"], r["stream"], r["kind"], r["object"]) for r in human) == sorted(
        [
            ("0", "left", want[k0]["kind"], "red cup"),
            ("0", "left", want[k0 + 1]["kind"], want[k0 + 1]["object"] or ""),
            ("1", "left", "hold", "plate"),
        ]
    )

    # ELAN: the corrected kinds and objects on the stream tiers, the moved edge at its frame's time
    root = ET.parse(out_dir / "episode_000001" / "labels.eaf").getroot()
    values = [a.findtext(".//ANNOTATION_VALUE") for a in root.iterfind(".//TIER[@TIER_ID='left:object']/ANNOTATION")]
    assert "plate" in values and "mug" not in values and "bowl" not in values
    assert root.find(".//MEDIA_DESCRIPTOR") is not None  # the dataset's video is linked
    # bob's mark on the right:review tier, referring to the first right row's annotation
    right0 = root.find(".//TIER[@TIER_ID='right']/ANNOTATION/ALIGNABLE_ANNOTATION")
    assert right0 is not None
    marks = list(root.iterfind(".//TIER[@TIER_ID='right:review']/ANNOTATION/REF_ANNOTATION"))
    assert [(m.get("ANNOTATION_REF"), m.findtext("ANNOTATION_VALUE")) for m in marks] == [
        (right0.get("ANNOTATION_ID"), "wrong")
    ]
    assert not list(root.iterfind(".//TIER[@TIER_ID='left:review']/ANNOTATION"))
    root0 = ET.parse(out_dir / "episode_000000" / "labels.eaf").getroot()
    slots = {s.get("TIME_SLOT_ID"): int(s.get("TIME_VALUE")) for s in root0.iterfind(".//TIME_SLOT")}
    assert round(new_end / fps0 * 1000) in slots.values()

    # LeRobot write-back: the corrected episode's frames carry the corrected row, the rest the originals'
    from phaselabel.datasets.lerobot import open_lerobot

    ds = open_lerobot(dest, profile="galaxea")
    table1 = pq.read_table(ds.data_path(1))
    table1 = table1.filter(pa.array(np.asarray(table1["episode_index"].to_numpy()) == 1))
    left = table1["annotation.left"].to_pylist()
    assert set(left[r1["start_frame"] : r1["end_frame"]]) == {"hold: hold (plate)"}
    table0 = pq.read_table(ds.data_path(0))
    table0 = table0.filter(pa.array(np.asarray(table0["episode_index"].to_numpy()) == 0))
    left0 = table0["annotation.left"].to_pylist()
    assert set(left0[r0["start_frame"] : new_end]) == {f"{r0['kind']}: {r0['verb']} (red cup)"}


def test_review_export_checks_its_flags_before_reading(labels_copy: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    db = tmp_path / "r.sqlite"
    make_study(labels_copy, db).close()
    cases = [
        ([str(db)], "nothing to export"),
        ([str(db), "--corrected", str(tmp_path / "o")], "--labels and --corrected go together"),
        ([str(db), "--labels", str(labels_copy), "--corrected", str(labels_copy)], "must differ from --labels"),
        ([str(db), "--labels", str(tmp_path), "--corrected", str(tmp_path / "o")], "holds no labelled episode"),
        ([str(db), "--out", "a.csv", "--write-back", str(tmp_path / "c")], "--write-back needs --labels"),
        ([str(tmp_path / "missing.sqlite"), "--out", "a.csv"], "does not exist"),
        ([str(db), "--db", str(tmp_path / "x.sqlite"), "--out", "a.csv"], "two databases given"),
    ]
    for args, message in cases:
        assert main(["review-export", *args]) == 2, args
        assert message in capsys.readouterr().err, args
    # no correction: nothing is written, the answers export still works (the database as positional DB)
    out = tmp_path / "none"
    assert (
        main(
            [
                "review-export",
                str(db),
                "--labels",
                str(labels_copy),
                "--corrected",
                str(out),
                "--out",
                str(tmp_path / "a.json"),
            ]
        )
        == 0
    )
    assert "corrected labels of 0 episode(s)" in capsys.readouterr().out
    assert not out.exists() and json.loads((tmp_path / "a.json").read_text())["answers"] == []
