"""Videos for the review page: each camera of each labelled episode as a browser-playable H.264 mp4.

Dataset videos may be AV1 or HEVC, and a LeRobot v3.0 episode is a window inside an mp4 shared with
other episodes. The page needs the episode alone, starting at time 0, in a codec every browser plays, so
each (episode, camera) is decoded once through the dataset's own frame source (which knows the window)
and encoded with libx264 into ``LABELS_DIR/.review_cache/video/episode_{index:06d}/{camera}.mp4``.
Later requests are served from that file (with HTTP range requests, so the browser can seek).
"""

from __future__ import annotations

import logging
import re
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from phaselabel.datasets.base import EpisodeSource
from phaselabel.layout import episode_dir
from phaselabel.review.study import ReviewError

__all__ = ["CACHE_DIR", "VideoCache"]

log = logging.getLogger(__name__)

#: The cache folder, relative to the labels folder.
CACHE_DIR = Path(".review_cache") / "video"

_CAMERA = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
# Frames fetched from the source per call while transcoding (bounded memory).
_BATCH_FRAMES = 32
# Keyframe interval of the cached file, seconds: short, so that seeking is quick.
_GOP_S = 0.5


class VideoCache:
    """Finds, transcodes once and caches the review videos of a dataset's episodes.

    Args:
        source: the dataset the labels were made from.
        labels_dir: the labels folder; the cache lives in :data:`CACHE_DIR` inside it.
        episodes: the episode indices that may be served (the labelled ones).
    """

    def __init__(self, source: EpisodeSource, labels_dir: str | Path, *, episodes: Sequence[int]) -> None:
        self.source = source
        self.root = (Path(labels_dir) / CACHE_DIR).resolve()
        self.episodes = frozenset(episodes)
        self._cameras: dict[int, tuple[str, ...]] = {}
        self._locks: dict[tuple[int, str], threading.Lock] = {}
        self._guard = threading.Lock()

    def check_episode(self, index: int) -> None:
        """Raise ReviewError (404) unless episode ``index`` is part of the study."""
        if index not in self.episodes:
            raise ReviewError(f"episode {index} is not part of this study", status=404)

    def cameras(self, index: int) -> tuple[str, ...]:
        """Camera names of an episode (``head``, ``left_wrist``, ``right_wrist`` where present), possibly none."""
        self.check_episode(index)
        with self._guard:
            known = self._cameras.get(index)
        if known is None:
            episode = self.source.load(index)
            try:
                known = tuple(sorted(episode.cameras, key=lambda c: (c != "head", c)))
            finally:
                episode.close()
            with self._guard:
                self._cameras[index] = known
        return known

    def path(self, index: int, camera: str) -> Path:
        """The cached H.264 file of one camera of one episode, transcoding it on first use.

        Raises:
            ReviewError: 404, the episode is not in the study or has no such camera.
            VideoError: the source video cannot be decoded or the encoder failed.
        """
        if not isinstance(camera, str) or not _CAMERA.match(camera):
            raise ReviewError(f"camera name {camera!r} is not valid", status=404)
        if camera not in self.cameras(index):
            raise ReviewError(f"episode {index} has no camera {camera!r}", status=404)
        target = episode_dir(self.root, index) / f"{camera}.mp4"
        if not target.resolve().is_relative_to(self.root):  # the checks above make this impossible; keep it so
            raise ReviewError(f"camera {camera!r} resolves outside the video cache", status=404)
        with self._guard:
            lock = self._locks.setdefault((index, camera), threading.Lock())
        with lock:
            if not target.is_file():
                self._transcode(index, camera, target)
        return target

    def _transcode(self, index: int, camera: str, target: Path) -> None:
        from phaselabel.video import write_video

        episode = self.source.load(index)
        try:
            frames = episode.cameras[camera]
            times = episode.timestamps.astype(float).tolist()

            def batches() -> Iterator[NDArray[np.uint8]]:
                for i in range(0, len(times), _BATCH_FRAMES):
                    for image in frames.frames_at(times[i : i + _BATCH_FRAMES]):
                        h, w = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2  # yuv420p needs even sizes
                        yield image[:h, :w]

            log.info("episode %d: transcoding camera %s (%d frames) to %s", index, camera, len(times), target)
            write_video(target, batches(), fps=episode.fps, codec="h264", gop_s=_GOP_S)
        finally:
            episode.close()
