"""One episode in memory: segment → reason → aggregate (design §2–§4), with nothing written.

:func:`label` is the whole method on one :class:`~phaselabel.episode.Episode`; the command line, the
batch workers and the library all run it, and write its :class:`Labels` afterwards with
:func:`phaselabel.export.episode.write_labels` (or not at all)::

    import phaselabel

    episode = phaselabel.open_source("sample").load(0)
    labels = phaselabel.label(episode)              # offline reasoner; pass a backend for a model
    print(labels.streams["left"][0].kind)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Literal

from phaselabel.aggregate.confidence import score_labels
from phaselabel.aggregate.graph import PossessionGraph
from phaselabel.aggregate.rows import STREAMS, Stream, StreamRow
from phaselabel.aggregate.streams import AggregationReport, AnsweredPhase, aggregate
from phaselabel.config import LabelConfig
from phaselabel.episode import Episode
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.run import EpisodeReasoning, ReasonTotals, reason_episode
from phaselabel.segment.pipeline import Segmentation, segment_episode

__all__ = ["Labels", "StageName", "label"]

#: The progress points of :func:`label`: segmented (count = phases), one phase reasoned (count = 1),
#: aggregated (count = rows).
StageName = Literal["segment", "phase", "aggregate"]


@dataclass(frozen=True, kw_only=True)
class Labels:
    """Everything :func:`label` found for one episode.

    Attributes:
        segmentation: the kinematic phases and gripper events (design §2).
        reasoning: one answer per phase and how each was obtained (design §3).
        streams: the rows of ``base``, ``left`` and ``right`` (design §4); each list covers ``[0, T)``.
        report: the aggregation's counts of rule applications and unknown verbs.
        graph: the possession graph across the arms: canonical object names, who holds what when, and the
            contradictions repaired or flagged (design §4.1).
        absent: the streams the robot does not have (``left``/``right`` arm, ``base``), in :data:`STREAMS`
            order: their rows only say so; ``streams.json`` lists them as ``absent`` and ``streams.png``
            draws no rails for them.
    """

    segmentation: Segmentation
    reasoning: EpisodeReasoning
    streams: Mapping[str, list[StreamRow]]
    report: AggregationReport
    graph: PossessionGraph = field(default_factory=PossessionGraph)
    absent: tuple[Stream, ...] = ()

    @property
    def episode_index(self) -> int:
        """The episode's index in its dataset."""
        return self.segmentation.episode_index

    @property
    def episode_id(self) -> str:
        """The episode's id."""
        return self.segmentation.episode_id

    @property
    def fps(self) -> float:
        """Frame rate, Hz."""
        return self.segmentation.fps

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return self.segmentation.n_frames

    @property
    def rows(self) -> dict[str, int]:
        """Rows per stream."""
        return {stream: len(rows) for stream, rows in self.streams.items()}

    @property
    def phases_used(self) -> int:
        """Phases that some row was made from (every phase, for a whole episode)."""
        return len({pid for rows in self.streams.values() for row in rows for pid in row.phase_ids})

    @property
    def totals(self) -> ReasonTotals:
        """Model calls, cache hits, fallbacks and tokens of this episode."""
        return self.reasoning.totals


def label(
    episode: Episode,
    backend: Backend | None = None,
    config: LabelConfig | None = None,
    *,
    cache: ResponseCache | None = None,
    limiter: RequestLimiter | None = None,
    repeat: int = 0,
    on_stage: Callable[[StageName, int], None] | None = None,
) -> Labels:
    """Label one episode: kinematic phases, one answer per phase, merged and repaired streams.

    Args:
        episode: the episode (cameras are only needed by a visual backend).
        backend: who answers; None: the offline kinematic reasoner (no model, no images).
        config: every stage's settings; None: the defaults.
        cache: the response cache of model answers, or None to ask every time.
        limiter: request limits shared with other episodes; None: this call's own, from ``config.reason``
            (made only for a visual backend).
        repeat: the repeat index sent with each request (stability runs ask again with 1, 2, …).
        on_stage: told ``("segment", phases)``, ``("phase", 1)`` per reasoned phase and
            ``("aggregate", rows)`` as the stages finish (progress display).

    Returns:
        The segmentation, the per-phase reasoning and the three streams.

    Raises:
        PhaselabelError: bad episode data, or a request cannot be built.
    """
    cfg = config or LabelConfig()
    answerer = backend if backend is not None else KinematicBackend(config=cfg.reason.kinematic)
    seg = segment_episode(episode, cfg.segment)
    if on_stage is not None:
        on_stage("segment", len(seg.phases))
    reasoning = reason_episode(
        episode,
        seg,
        answerer,
        config=cfg.reason,
        frames=cfg.frames,
        cache=cache,
        limiter=limiter,
        repeat=repeat,
        on_phase=None if on_stage is None else (lambda _record: on_stage("phase", 1)),
    )
    missing = {arm for arm in ("left", "right") if arm not in seg.arms} | ({"base"} if seg.base is None else set())
    absent = tuple(stream for stream in STREAMS if stream in missing)
    answered = [AnsweredPhase(p, r.answer, r.provenance) for p, r in zip(seg.phases, reasoning.phases, strict=True)]
    result = aggregate(
        answered,
        seg.events,
        timestamps=episode.timestamps,
        fps=episode.fps,
        config=cfg.aggregate,
        possession=seg.possession,
        activity=seg.arm_active,
        inventory=reasoning.inventory,
        inventory_source=reasoning.inventory_source,
        base=seg.base,
        absent=absent,
    )
    # after every rule and the consistency check's flags: how sure each row is (design §5.1)
    streams = score_labels(result.streams, seg, reasoning, cfg.confidence)
    labels = Labels(
        segmentation=seg, reasoning=reasoning, streams=streams, report=result.report, graph=result.graph, absent=absent
    )
    if on_stage is not None:
        on_stage("aggregate", sum(labels.rows.values()))
    return labels
