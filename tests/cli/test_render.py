"""The ``render`` command: what it prints, and its errors (exit 2, nothing written, no traceback)."""

from __future__ import annotations

from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.datasets.synthetic import generate
from phaselabel.testing.lerobot_writer import write_lerobot

av = pytest.importorskip("av")
pytest.importorskip("PIL")


@pytest.fixture(scope="module")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A one-episode LeRobot v3.0 dataset with videos, and its labels folder."""
    tmp = tmp_path_factory.mktemp("render-cli")
    root = write_lerobot(
        [generate("pick_place", seed=0, fps=15.0)], tmp / "ds", version="v3.0", video_size=(64, 48), codec="h264"
    )
    labels = tmp / "labels"
    base = ["label", str(root), "--profile", "galaxea", "--out", str(labels), "--no-figures", "-q"]
    assert main([*base, "--executor", "inline"]) == 0
    return root, labels


def _render(root: Path, labels: Path, out: Path, *flags: str) -> list[str]:
    return ["render", str(labels), "--dataset", str(root), "--profile", "galaxea", "--out", str(out), *flags]


def test_render_writes_the_clip(
    labelled: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, labels = labelled
    out = tmp_path / "clip.mp4"
    capsys.readouterr()
    assert main(_render(root, labels, out, "--episode", "0", "--width", "320")) == 0
    n = generate("pick_place", seed=0, fps=15.0).episode.n_frames
    assert capsys.readouterr().out == f"wrote {out}: {n} frames, 320x354, 15 fps, camera head, h264\n"
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.width, stream.codec_context.height) == (320, 240 + 84 + 30)
        assert sum(1 for _ in container.decode(video=0)) == n


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--episode", "7"], "no episode 7 (episodes: 0)"),
        (["--episode", "0", "--camera", "top"], "no camera 'top'; the episode has head"),
        (["--episode", "0", "--width", "99"], "RenderConfig.width_px must be an even number >= 160, got 99"),
    ],
)
def test_render_errors(
    labelled: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    root, labels = labelled
    out = tmp_path / "clip.mp4"
    assert main(_render(root, labels, out, *flags)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("phaselabel: error:") == 1 and "Traceback" not in err
    assert not out.exists()


def test_render_needs_labels_and_cameras(
    labelled: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, labels = labelled
    out = tmp_path / "clip.mp4"
    assert main(_render(root, tmp_path / "nolabels", out, "--episode", "0")) == 2
    assert "episode 0 is not labelled in" in capsys.readouterr().err
    plain = write_lerobot([generate("pick_place", seed=0, fps=15.0)], tmp_path / "plain", version="v2.1", videos=False)
    assert main(_render(plain, labels, out, "--episode", "0")) == 2
    assert "the episode has no cameras, so there is nothing to render" in capsys.readouterr().err
    assert not out.exists()
