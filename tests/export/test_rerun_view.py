"""The rerun recording (``phaselabel.export.rerun_view``), read back with rerun's own ``.rrd`` reader."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import phaselabel
from phaselabel.batch.executors import InlineExecutor
from phaselabel.cli import main
from phaselabel.datasets.synthetic import generate
from phaselabel.errors import ConfigError
from phaselabel.export.phases import read_phases
from phaselabel.export.rerun_view import KIND_CODES, ViewConfig, write_rerun
from phaselabel.export.streams import read_streams
from phaselabel.layout import PHASES_FILE, STREAMS_FILE, episode_dir
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.run import label_dataset
from phaselabel.testing.lerobot_writer import write_lerobot

pytest.importorskip("rerun")
from rerun.chunk import RrdReader

SYNTHETIC = "synthetic:pick_place:0@15"


def _read(path: Path) -> dict[str, dict[str, list[Any]]]:
    """Per entity path, per column (``time`` in seconds, ``frame``, ``Archetype:field``), every row's value."""
    out: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(path).stream():
        columns = chunk.to_record_batch().to_pydict()
        for name, values in columns.items():
            if name == "time":
                values = [v.total_seconds() for v in values]
            out[chunk.entity_path][name].extend(values)
    return out


@pytest.fixture(scope="module")
def synthetic_labels(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("labels")
    label_dataset(
        phaselabel.open_source(SYNTHETIC), out, indices=[0], backend=KinematicBackend(), executor=InlineExecutor()
    )
    return out


def test_the_recording_holds_signals_phases_streams_and_events(synthetic_labels: Path, tmp_path: Path) -> None:
    episode = phaselabel.open_source(SYNTHETIC).load(0)
    out = tmp_path / "ep.rrd"
    result = write_rerun(synthetic_labels, episode, 0, out)
    assert result.path == out and out.is_file()
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left
    streams = read_streams(episode_dir(synthetic_labels, 0) / STREAMS_FILE).streams
    phases = read_phases(episode_dir(synthetic_labels, 0) / PHASES_FILE)
    data = _read(out)

    for arm in ("left", "right"):
        for axis in ("x", "y", "z"):
            assert f"/signals/{arm}/ee/{axis}" in data
        assert f"/signals/{arm}/gripper/command" in data
    ee = data["/signals/left/ee/x"]
    assert ee["frame"] == list(range(episode.n_frames))
    np.testing.assert_allclose(ee["time"], episode.timestamps - episode.timestamps[0], atol=1e-9)
    np.testing.assert_allclose([v[0] for v in ee["Scalars:scalars"]], episode.left_ee[:, 0])  # type: ignore[index]
    # the recording spans exactly the episode
    times = [t for entity in data.values() for t in entity.get("time", [])]
    assert min(times) == 0.0
    assert max(times) == pytest.approx(float(episode.timestamps[-1] - episode.timestamps[0]))

    assert len(data["/phases"]["TextLog:text"]) == len(phases.phases) == result.phases
    assert data["/phases"]["frame"] == [p.start_frame for p in phases.phases]
    assert data["/phases"]["TextLog:text"][0][0].startswith(f"phase 0: {phases.phases[0].label}")
    for stream in ("base", "left", "right"):
        rows = streams.get(stream, [])
        texts = data[f"/labels/{stream}"]["TextLog:text"] if rows else []
        assert len(texts) == len(rows) == result.rows[stream]
        if rows:
            assert sorted(data[f"/labels/{stream}"]["frame"]) == sorted(r.start_frame for r in rows)
            kinds = [v[0] for v in data[f"/labels/{stream}/kind"]["Scalars:scalars"]]
            assert sorted(kinds) == sorted(float(KIND_CODES.get(r.kind, -1)) for r in rows)
    assert sum(len(streams.get(s, [])) for s in ("left", "right")) > 0
    events = [(e.arm, e.frame, 1.0 if e.kind == "close" else 0.0) for e in phases.events]
    assert events and result.events == len(events)
    logged = [
        (arm, f, v[0])
        for arm in ("left", "right")
        for f, v in zip(data[f"/events/{arm}"]["frame"], data[f"/events/{arm}"]["Scalars:scalars"], strict=True)
    ]
    assert sorted(logged) == sorted(events)
    assert result.images == 0  # the synthetic source has no cameras


def test_cameras_are_logged_every_n_th_frame(tmp_path: Path) -> None:
    pytest.importorskip("av")
    fps = 15.0
    ds = write_lerobot(
        [generate("pick_place", seed=0, fps=fps)],
        tmp_path / "ds",
        version="v3.0",
        layout="galaxea",
        video_size=(32, 24),
        codec="h264",
    )
    labels = tmp_path / "labels"
    source = phaselabel.open_source(str(ds), profile="galaxea")
    label_dataset(source, labels, indices=[0], backend=KinematicBackend(), executor=InlineExecutor())
    episode = source.load(0)
    try:
        result = write_rerun(labels, episode, 0, tmp_path / "cam.rrd", config=ViewConfig(every_s=2.0))
    finally:
        episode.close()
        source.close()
    data = _read(tmp_path / "cam.rrd")
    cameras = sorted(e for e in data if e.startswith("/cameras/"))
    assert cameras == sorted(f"/cameras/{name}" for name in episode.cameras)
    expected = list(range(0, episode.n_frames, 30))  # 2 s at 15 fps
    for entity in cameras:
        assert data[entity]["frame"] == expected
    assert result.images == len(expected) * len(cameras)


def test_write_rerun_refuses_unlabelled_episodes_and_no_sink(synthetic_labels: Path, tmp_path: Path) -> None:
    episode = phaselabel.open_source(SYNTHETIC).load(0)
    with pytest.raises(ConfigError, match="not labelled"):
        write_rerun(tmp_path, episode, 0, tmp_path / "x.rrd")
    with pytest.raises(ConfigError, match="out_path"):
        write_rerun(synthetic_labels, episode, 0, None)
    with pytest.raises(ConfigError, match="every_s"):
        ViewConfig(every_s=0)
    assert not (tmp_path / "x.rrd").exists()


def test_cli_view_writes_the_recording(
    synthetic_labels: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ep.rrd"
    assert main(["view", str(synthetic_labels), "--dataset", SYNTHETIC, "--episode", "0", "--out", str(out)]) == 0
    assert out.is_file()
    assert capsys.readouterr().out.startswith(f"wrote {out}: 0 images, ")


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--episode", "7", "--out", "ep.rrd"], "no episode 7"),
        (["--episode", "0"], "give --out FILE.rrd, --spawn, or both"),
    ],
)
def test_cli_view_bad_input_exits_2(
    synthetic_labels: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["view", str(synthetic_labels), "--dataset", SYNTHETIC, *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
