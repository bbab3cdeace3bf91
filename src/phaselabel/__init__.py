"""phaselabel: automatic subtask labels for bimanual mobile-manipulation demonstrations.

The public surface: open a dataset (:func:`open_source`), label an episode in memory (:func:`label`,
returning :class:`Labels`), or segment it only (:func:`segment_episode`); every setting lives in
:class:`LabelConfig` and the per-stage configs it holds.
"""

from __future__ import annotations

from phaselabel._version import __version__
from phaselabel.config import AggregateConfig, EpisodeConfig, FramesConfig, LabelConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.source import open_source
from phaselabel.episode import Episode, ReferenceAnnotation
from phaselabel.errors import EpisodeError, PhaselabelError
from phaselabel.export.frame import read_labels
from phaselabel.pipeline import Labels, label
from phaselabel.segment import Phase, Segmentation, segment_episode

__all__ = [
    "AggregateConfig",
    "Episode",
    "EpisodeConfig",
    "EpisodeError",
    "FramesConfig",
    "LabelConfig",
    "Labels",
    "Phase",
    "PhaselabelError",
    "ReasonConfig",
    "ReferenceAnnotation",
    "SegmentConfig",
    "Segmentation",
    "__version__",
    "label",
    "open_source",
    "read_labels",
    "segment_episode",
]
