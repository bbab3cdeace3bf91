"""The dataset interface: what every source of episodes provides (design §1, §6).

Readers (:mod:`~phaselabel.datasets.lerobot`, :mod:`~phaselabel.datasets.rlds`) and the scripted
source of :mod:`~phaselabel.datasets.source` implement :class:`EpisodeSource`; the runners, the
review app and the evaluation tools only use this interface.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from phaselabel.datasets.synthetic import GroundTruth
from phaselabel.episode import Episode

__all__ = ["EpisodeSource"]


@runtime_checkable
class EpisodeSource(Protocol):
    """A dataset: a list of episode indices and a loader for each.

    Subclass it to inherit the defaults of :meth:`truth`, :meth:`close` and :attr:`notes`; any
    object with all of its members also satisfies it.

    Notes:
        * Episodes load independently: a bad episode raises its own
          :class:`~phaselabel.errors.DatasetError` or :class:`~phaselabel.errors.EpisodeError`
          and the others still load, so a batch run goes on with the next one.
        * An episode's cameras may hold open video decoders; whoever loads it calls
          :meth:`Episode.close() <phaselabel.episode.Episode.close>` when done with it.
        * :meth:`close` releases what the source itself holds open; the default holds nothing.

    Attributes:
        name: the dataset name used in messages.
        notes: guesses made while opening the dataset and other remarks, one readable line each
            (the default: none).
    """

    name: str
    notes: Sequence[str] = ()

    def indices(self) -> list[int]:
        """Episode indices available."""
        ...

    def load(self, index: int) -> Episode:
        """Load one episode."""
        ...

    def truth(self, index: int) -> GroundTruth | None:
        """Exact ground truth, where the source has it (synthetic episodes)."""
        return None

    def close(self) -> None:
        """Release what the source holds open (the default holds nothing)."""
        return None
