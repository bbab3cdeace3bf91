"""The video files behind an episode's cameras, as the ELAN and Label Studio exports link them."""

from __future__ import annotations

import mimetypes
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from phaselabel.episode import Episode, FrameSource

__all__ = ["EpisodeVideo", "episode_videos", "video_mime_type"]


@dataclass(frozen=True, kw_only=True)
class EpisodeVideo:
    """One camera's video file.

    Attributes:
        camera: camera name (``head``, ``left_wrist``, …).
        path: the video file (absolute).
        offset_s: file time of the episode's first frame, seconds (LeRobot v3.0 packs many episodes into one
            file; 0 for a file of its own).
    """

    camera: str
    path: Path
    offset_s: float = 0.0

    @property
    def mime_type(self) -> str:
        """The file's MIME type (see :func:`video_mime_type`)."""
        return video_mime_type(self.path)


def video_mime_type(path: str | Path) -> str:
    """The MIME type of a video file from its name, e.g. ``video/mp4``; ``video/mp4`` when the suffix is unknown."""
    guessed = mimetypes.guess_type(str(path))[0]
    return guessed if guessed is not None and guessed.startswith("video/") else "video/mp4"


def _video_of(camera: str, frames: FrameSource) -> EpisodeVideo | None:
    # a camera is linkable when its frames come from a file (VideoFrameSource has ``path`` and ``offset_s``);
    # frames decoded from images in memory (RLDS, synthetic renders) have no file to link
    path = getattr(frames, "path", None)
    if not isinstance(path, Path | str):
        return None
    offset = getattr(frames, "offset_s", 0.0)
    return EpisodeVideo(
        camera=camera, path=Path(path).resolve(), offset_s=float(offset) if isinstance(offset, int | float) else 0.0
    )


def episode_videos(episode: Episode | Mapping[str, FrameSource]) -> list[EpisodeVideo]:
    """The video files of an episode's cameras: ``head`` first, then the others by name.

    Args:
        episode: the episode, or its ``cameras`` mapping.

    Returns:
        One entry per camera whose frames come from a video file; cameras without a file are left out.
    """
    cameras = episode.cameras if isinstance(episode, Episode) else episode
    out = []
    for name in sorted(cameras, key=lambda c: (c != "head", c)):
        video = _video_of(name, cameras[name])
        if video is not None:
            out.append(video)
    return out
