from __future__ import annotations

import itertools
import json
import random
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.errors import ConfigError
from phaselabel.review.study import (
    ClipConfig,
    ClipRecord,
    PlaybackConfig,
    ReviewError,
    Study,
    StudyConfig,
    build_clips,
    clip_windows,
    hidden_questions,
    labelled_episodes,
)

CFG = ClipConfig(clip_s=20.0, min_clip_s=8.0, max_clip_s=40.0)


def test_clip_windows_cut_at_the_boundary_nearest_the_target_length() -> None:
    # 19 and 21 are equally near 20: the earlier wins; then 33 is the only candidate in [27, 37]
    assert clip_windows([21, 3, 9, 19, 33, 45, -1], 45.0, CFG) == [(0.0, 19.0), (19.0, 33.0), (33.0, 45.0)]


def test_clip_windows_cut_inside_a_row_without_a_boundary_and_merge_a_short_tail() -> None:
    assert clip_windows([], 50.0, CFG) == [(0.0, 20.0), (20.0, 40.0), (40.0, 50.0)]
    assert clip_windows([], 27.0, CFG) == [(0.0, 27.0)]  # a 7 s tail would be shorter than min_clip_s
    assert clip_windows([2.0], 5.0, CFG) == [(0.0, 5.0)]
    with pytest.raises(ValueError, match="duration_s must be positive"):
        clip_windows([], 0.0, CFG)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"clip_s": 0}, "clip_s must be a positive number of seconds, got 0"),
        ({"min_clip_s": 30.0}, "min_clip_s <= clip_s <= max_clip_s"),
        ({"max_clip_s": float("nan")}, "max_clip_s must be a positive"),
    ],
)
def test_clip_config_rejects_bad_lengths(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        ClipConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"still_speed": 0.5}, r"still_speed must be a factor in \[1, 8\], got 0.5"),
        ({"still_speed": 10}, r"still_speed must be a factor in \[1, 8\], got 10"),
        ({"still_min_s": 0}, "still_min_s must be a positive number of seconds, got 0"),
        ({"still_margin_s": -0.1}, r"still_margin_s must be seconds >= 0, got -0.1"),
        ({"still_margin_s": True}, "still_margin_s must be seconds >= 0, got True"),
    ],
)
def test_playback_config_rejects_bad_values(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        PlaybackConfig(**kwargs)


def test_playback_config_defaults_are_what_the_page_gets() -> None:
    assert PlaybackConfig().to_dict() == {"still_speed": 4.0, "still_min_s": 1.0, "still_margin_s": 0.5}


def _clip(idle: tuple[bool, bool, bool]) -> ClipRecord:
    left, right, base = idle
    return ClipRecord(
        clip_id="c",
        dataset="d",
        task="",
        episode_index=0,
        start_s=0,
        end_s=1,
        idle_left=left,
        idle_right=right,
        idle_base=base,
    )


def test_hidden_questions_follow_the_exclusion_rules() -> None:
    assert hidden_questions(_clip((False, False, False))) == set()
    assert hidden_questions(_clip((True, False, True))) == {"left", "base"}
    assert hidden_questions(_clip((True, True, True))) == {"left", "right", "base", "time"}


def test_build_clips_cover_each_episode_and_flag_idle_streams(labelled) -> None:  # type: ignore[no-untyped-def]
    from phaselabel.export.streams import read_streams

    cfg = ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0)
    clips = build_clips(labelled.labels, dataset="ds", tasks={0: "pick"}, config=cfg)
    assert labelled_episodes(labelled.labels) == [0, 1]
    for index in (0, 1):
        doc = read_streams(labelled.labels / f"episode_{index:06d}" / "streams.json")
        mine = [c for c in clips if c.episode_index == index]
        assert [c.clip_id for c in mine] == [f"e{index:06d}c{k:03d}" for k in range(len(mine))]
        assert mine[0].start_s == 0.0 and mine[-1].end_s == pytest.approx(doc.streams["left"][-1].end_s)
        assert all(a.end_s == b.start_s for a, b in itertools.pairwise(mine))
        phases = json.loads((labelled.labels / f"episode_{index:06d}" / "phases.json").read_text())["phases"]
        starts = {round(r.start_s, 6) for rows in doc.streams.values() for r in rows}
        starts |= {round(p["start_s"], 6) for p in phases}
        duration = mine[-1].end_s
        for c in mine:
            assert 4.0 <= c.end_s - c.start_s <= 16.0 or len(mine) == 1
            for stream in ("left", "right", "base"):
                inside = [r for r in doc.streams[stream] if r.start_s < c.end_s and r.end_s > c.start_s]
                assert c.idle(stream) == all(r.kind == "idle" for r in inside)
        # a cut lies on a row boundary whenever one is in the allowed window
        for c in mine[:-1]:
            allowed = [s for s in starts if c.start_s + 4.0 <= s <= c.start_s + 16.0 and duration - s >= 4.0]
            assert c.end_s in starts or not allowed
    assert {c.task for c in clips if c.episode_index == 0} == {"pick"}


def _study(tmp_path: Path, labelled, **kwargs: object) -> Study:  # type: ignore[no-untyped-def]
    study = Study(tmp_path / "s.sqlite", config=StudyConfig(**kwargs))  # type: ignore[arg-type]
    clips = build_clips(
        labelled.labels, dataset="ds", tasks={}, config=ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0)
    )
    assert study.set_up(clips, {"dataset": "ds"}) is True
    assert study.set_up(clips, {"dataset": "ds"}) is False  # an existing study is kept
    return study


def test_reviewers_balance_episodes_and_record_a_reproducible_shuffle(tmp_path: Path, labelled) -> None:  # type: ignore[no-untyped-def]
    with _study(tmp_path, labelled, episodes_per_reviewer=1, seed=5) as study:
        firsts = []
        first_a = study.register("a")
        for rid in ("a", "b", "c", "d"):
            rec = study.register(rid)
            clips = study.assignments(rid)
            assert [c["position"] for c in clips] == list(range(len(clips)))
            assert len({c["episode_index"] for c in clips}) == 1
            firsts.append(clips[0]["episode_index"])
            assert rec["profile"] is None and rec["n_clips"] == len(clips)
        assert firsts == [0, 1, 0, 1]  # the least-covered episode first
        assert study.register("a") == first_a  # re-registering changes nothing
        assert study.assignments("a")[0]["episode_index"] == firsts[0]
    with _study(tmp_path / "again", labelled, seed=5) as again:
        rec = again.register("a")
        assert rec["seed"] == first_a["seed"]  # same study seed and id: same reviewer seed
        eps = list(dict.fromkeys(c["episode_index"] for c in again.assignments("a")))
        expected = [0, 1]
        random.Random(rec["seed"]).shuffle(expected)
        assert eps == expected


def test_the_confidence_order_serves_the_least_confident_clips_first_and_unknown_last(tmp_path: Path, labelled) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    clips = build_clips(
        labelled.labels, dataset="ds", tasks={}, config=ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0)
    )
    rng = random.Random(3)
    values = [None if k % 4 == 0 else round(rng.choice([0.1, 0.4, 0.4, 0.8]), 2) for k in range(len(clips))]
    clips = [replace(c, confidence=v) for c, v in zip(clips, values, strict=True)]
    with Study(tmp_path / "c.sqlite", config=StudyConfig(seed=4, order="confidence")) as study:
        study.set_up(clips, {"dataset": "ds"})
        study.register("doubt")
        order = [c["clip_id"] for c in study.assignments("doubt")]
    with Study(tmp_path / "s.sqlite", config=StudyConfig(seed=4)) as plain:
        plain.set_up(clips, {"dataset": "ds"})
        plain.register("doubt")  # same seed and id: the same shuffle
        shuffled = [c["clip_id"] for c in plain.assignments("doubt")]
        assert plain.reviewer("doubt")["clip_order"] == "shuffled"
    conf = {c.clip_id: c.confidence for c in clips}
    expected = sorted(shuffled, key=lambda cid: (conf[cid] is None, conf[cid] or 0.0, shuffled.index(cid)))
    assert order == expected and order != shuffled
    assert [conf[cid] for cid in order][: values.count(0.1)] == [0.1] * values.count(0.1)
    assert all(conf[cid] is None for cid in order[len(order) - values.count(None) :])
    with pytest.raises(ConfigError, match=r"StudyConfig\.order must be one of shuffled, confidence"):
        StudyConfig(order="random")
    with pytest.raises(ConfigError, match="conflict_tolerance_s must be seconds >= 0"):
        StudyConfig(conflict_tolerance_s=-1.0)


def test_answers_upsert_record_hidden_questions_and_reject_bad_writes(tmp_path: Path, labelled) -> None:  # type: ignore[no-untyped-def]
    with _study(tmp_path, labelled) as study:
        study.register("r1")
        hidden_clip = next(c for c in study.clips.values() if hidden_questions(c) and "time" not in hidden_questions(c))
        open_clip = next(c for c in study.clips.values() if not hidden_questions(c) & {"time", "left"})
        hidden = hidden_questions(hidden_clip)
        visible = next(q for q in ("time", "left", "right", "base") if q not in hidden)
        stored = study.save_answers("r1", hidden_clip.clip_id, {visible: "fair"}, client_id="x1")
        assert stored == {visible: "fair", **dict.fromkeys(hidden, "not_applicable")}
        stored = study.save_answers("r1", hidden_clip.clip_id, {visible: "not_fair"}, client_id="x2")
        assert stored[visible] == "not_fair"
        rows = study.all_answers()
        assert len(rows) == 1 + len(hidden) and {r["client_id"] for r in rows if r["question"] == visible} == {"x2"}
        bad = [
            (("nobody", open_clip.clip_id, {"time": "fair"}), 404, "no reviewer 'nobody'"),
            (("r1", "e999999c000", {"time": "fair"}), 404, "no clip 'e999999c000'"),
            (("r1", open_clip.clip_id, {"mood": "fair"}), 422, "unknown question 'mood'"),
            (("r1", open_clip.clip_id, {"time": "great"}), 422, "unknown answer 'great'"),
            (("r1", open_clip.clip_id, {"time": "not_applicable"}), 422, "'time' is asked in this clip"),
            (("r1", hidden_clip.clip_id, {sorted(hidden)[0]: "fair"}), 422, "is not asked in this clip"),
        ]
        for args, status, message in bad:
            with pytest.raises(ReviewError, match=message) as info:
                study.save_answers(*args)
            assert info.value.status == status
        assert study.all_answers() == rows
        with pytest.raises(ReviewError, match="robotics_experience must be one of none, some, regular"):
            study.set_profile("r1", robotics_experience="lots", annotation_experience="none", dataset_familiarity="no")
        prof = study.set_profile(
            "r1", robotics_experience="some", annotation_experience="none", dataset_familiarity="yes"
        )
        assert prof["profile"] == {
            "robotics_experience": "some",
            "annotation_experience": "none",
            "dataset_familiarity": "yes",
        }
        with pytest.raises(ReviewError, match=r"reviewer id '\.\./x' is not valid"):
            study.register("../x")
        assert study.check() == []


def test_review_export_writes_csv_and_json(tmp_path: Path, labelled, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    with _study(tmp_path, labelled) as study:
        study.register("r1")
        clip = next(c for c in study.clips.values() if hidden_questions(c) == {"base"})
        study.save_answers("r1", clip.clip_id, {"time": "fair", "left": "cannot_judge"})
    assert main(["review-export", "--db", str(tmp_path / "s.sqlite"), "--out", str(tmp_path / "a.csv")]) == 0
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert lines[0].startswith("reviewer_id,name,robotics_experience") and len(lines) == 4
    assert lines[1].split(",")[7] == clip.clip_id and lines[1].split(",")[13:15] == ["time", "fair"]
    assert main(["review-export", "--db", str(tmp_path / "s.sqlite"), "--out", str(tmp_path / "a.json")]) == 0
    doc = json.loads((tmp_path / "a.json").read_text())
    assert [(a["question"], a["answer"]) for a in doc["answers"]] == [
        ("time", "fair"),
        ("left", "cannot_judge"),
        ("base", "not_applicable"),
    ]
    assert "exported 3 answer(s)" in capsys.readouterr().out
    assert main(["review-export", "--db", str(tmp_path / "s.sqlite"), "--out", str(tmp_path / "a.txt")]) == 2
    assert main(["review-export", "--db", str(tmp_path / "missing.sqlite"), "--out", str(tmp_path / "a.csv")]) == 2


def test_review_refuses_a_folder_without_labels(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    args = ["review", str(tmp_path / "empty"), "--dataset", "synthetic:pick_place", "--db", str(tmp_path / "r.sqlite")]
    assert main(args) == 2
    assert "holds no labelled episode (episode_XXXXXX/streams.json); run phaselabel label" in capsys.readouterr().err
    assert main([*args, "--clip-s", "50"]) == 2
    assert "min_clip_s <= clip_s <= max_clip_s" in capsys.readouterr().err


def test_the_object_inventory_is_the_rows_names_then_the_files_objects_list(labels_copy: Path) -> None:
    from phaselabel.review.study import read_episode_rows

    path = labels_copy / "episode_000000" / "streams.json"
    doc = json.loads(path.read_text())
    used = list(dict.fromkeys(r["object"] for rs in doc["streams"].values() for r in rs if r["object"]))
    doc["objects"] = [
        {"name": "red cup", "synonyms": ["mug", "cup"]},
        {"name": used[0], "synonyms": ["thing"]},
        {"name": "tray", "synonyms": []},
    ]
    path.write_text(json.dumps(doc))
    rows = read_episode_rows(labels_copy, 0)
    assert rows.objects == (
        *((n, ("thing",) if n == used[0] else ()) for n in used),
        ("red cup", ("mug", "cup")),
        ("tray", ()),
    )
    assert rows.fps == doc["fps"] and rows.n_frames == doc["n_frames"]
    assert rows.streams["left"] == doc["streams"]["left"]
