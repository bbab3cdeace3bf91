"""Write one episode's results into its folder (design §7): what ``segment`` and ``label`` leave behind.

Both writers take results already computed in memory (:class:`~phaselabel.segment.pipeline.Segmentation`,
:class:`~phaselabel.pipeline.Labels`); nothing is read back or computed twice. Every file is written
atomically, and ``streams.json`` — whose presence marks a labelled episode done — is written last.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel._shared.atomic import atomic_write_json
from phaselabel.config import AggregateConfig
from phaselabel.episode import Episode
from phaselabel.export.eaf import write_eaf
from phaselabel.export.media import episode_videos
from phaselabel.export.phases import write_phases
from phaselabel.export.reasoning import write_reasoning
from phaselabel.export.streams import StreamsFile, streams_document
from phaselabel.layout import EAF_FILE, PHASES_FILE, STREAMS_FILE, TRUTH_FILE, reasoning_file_name
from phaselabel.segment.pipeline import Segmentation

if TYPE_CHECKING:
    from phaselabel.datasets.synthetic import GroundTruth
    from phaselabel.pipeline import Labels

__all__ = ["phases_extra", "streams_model", "write_labels", "write_segmentation", "write_truth"]


def phases_extra(source_name: str, episode: Episode) -> dict[str, object]:
    """The provenance fields of ``phases.json``: the dataset, where the episode came from, what was repaired."""
    return {"source": source_name, "episode_source": episode.source, "repairs": list(episode.repairs)}


def write_truth(folder: Path, truth: GroundTruth, truth_times: list[tuple[float, float, str]], index: int) -> Path:
    """``truth.json``: a synthetic episode's exact ground truth (phases, activity, events, labels)."""
    return atomic_write_json(
        folder / TRUTH_FILE,
        {
            "schema_version": 1,
            "episode_index": index,
            "scenario": truth.scenario,
            "seed": truth.seed,
            "fps": truth.fps,
            "phases": [{"start_s": round(s, 6), "end_s": round(e, 6), "label": lab} for s, e, lab in truth_times],
            "activity": {k: [list(iv) for iv in v] for k, v in truth.activity.items()},
            "events": [{"arm": e.arm, "kind": e.kind, "frame": e.frame, "t_s": e.t_s} for e in truth.events],
            "labels": {
                k: [{"start_s": iv.start_s, "end_s": iv.end_s, "label": iv.label, "target": iv.target} for iv in v]
                for k, v in truth.labels.items()
            },
        },
    )


def write_segmentation(
    folder: Path,
    seg: Segmentation,
    episode: Episode,
    *,
    source_name: str,
    truth: GroundTruth | None = None,
    truth_times: list[tuple[float, float, str]] | None = None,
    figures: bool = True,
) -> list[Path]:
    """What ``segment`` writes for one episode: ``phases.json``, ``truth.json`` (synthetic) and figures.

    Args:
        folder: the episode's folder.
        seg: its segmentation.
        episode: the episode (provenance and reference annotations).
        source_name: the dataset's name.
        truth: a synthetic episode's ground truth, or None.
        truth_times: the ground-truth phases ``(start_s, end_s, label)`` (with ``truth``).
        figures: also write the segmentation figures.

    Returns:
        The files written.
    """
    written = [write_phases(folder / PHASES_FILE, seg, extra=phases_extra(source_name, episode))]
    if truth is not None:
        written.append(write_truth(folder, truth, truth_times or [], seg.episode_index))
    if figures:
        from phaselabel import plots  # matplotlib is an optional extra

        written += plots.write_figures(seg, folder, reference=episode.reference, truth_phases=truth_times)
    return written


def streams_model(labels: Labels, *, aggregate_config: AggregateConfig | None = None) -> StreamsFile:
    """The validated ``streams.json`` document of ``labels`` (what :func:`write_labels` writes), in memory."""
    return StreamsFile.model_validate(_streams_doc(labels, aggregate_config))


def _streams_doc(labels: Labels, aggregate_config: AggregateConfig | None) -> dict[str, object]:
    extra = {
        "backend": labels.reasoning.backend,
        "model": labels.reasoning.model,
        "visual": labels.reasoning.visual,
        "aggregate_config": (aggregate_config or AggregateConfig()).to_dict(),
        "fallback_phases": [p.index for p in labels.reasoning.phases if p.fallback is not None],
    }
    return streams_document(
        labels.episode_index,
        labels.episode_id,
        labels.fps,
        labels.n_frames,
        labels.streams,
        extra=extra,
        possession=labels.segmentation.possession,
        graph=labels.graph,
        absent=labels.absent,
    )


def write_labels(
    folder: Path,
    labels: Labels,
    episode: Episode,
    *,
    source_name: str,
    figures: bool = True,
    aggregate_config: AggregateConfig | None = None,
) -> list[Path]:
    """What ``label`` writes for one episode, ``streams.json`` last.

    Files: ``phases.json``, ``reasoning.json``, ``labels.eaf``, the segmentation figures and
    ``streams.png`` (with ``figures``), then ``streams.json``.

    Args:
        folder: the episode's folder.
        labels: the episode's labels.
        episode: the episode (provenance and reference annotations).
        source_name: the dataset's name.
        figures: also write the figures.
        aggregate_config: the aggregation settings the labels were made with (recorded in ``streams.json``).

    Returns:
        The files written, in order.
    """
    seg = labels.segmentation
    written = [
        write_phases(folder / PHASES_FILE, seg, extra=phases_extra(source_name, episode)),
        write_reasoning(
            folder / reasoning_file_name(labels.reasoning.repeat), labels.reasoning, extra={"source": source_name}
        ),
        write_eaf(
            folder / EAF_FILE,
            labels.streams,
            phases=seg.phases,
            references=episode.reference,
            media=episode_videos(episode),
        ),
    ]
    if figures:
        from phaselabel import plots  # matplotlib is an optional extra

        written += plots.write_figures(seg, folder, reference=episode.reference)
        written.append(
            plots.plot_streams(
                seg.phases,
                [p.answer for p in labels.reasoning.phases],
                labels.streams,
                folder / "streams.png",
                reference=episode.reference,
                title=f"Episode {episode.episode_id}: phases and label streams",
                graph=labels.graph,
                absent=labels.absent,
            )
        )
    written.append(atomic_write_json(folder / STREAMS_FILE, _streams_doc(labels, aggregate_config)))
    return written
