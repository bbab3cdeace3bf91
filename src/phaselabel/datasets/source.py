"""Opening a dataset by name: the one entry point the command line uses.

Sources:
- a LeRobot dataset folder (v2.1 or v3.0; it has ``meta/info.json``), read with a built-in
  profile (``galaxea``, ``behavior1k``, ``generic``) or a mapping file;
- an RLDS / TFDS build folder (``dataset_info.json`` and ``*.tfrecord*`` shards), e.g. Galaxea RLDS;
- ``sample``: the bundled demo dataset;
- ``synthetic:SCENARIO[:SEED][@FPS]``: one scripted episode with ground truth, e.g. ``synthetic:handover:3@30``;
- ``synthetic:suite[@FPS]``: the benchmark suite (every scenario × seeds 0–2 × 15 and 30 Hz, or one rate).

The interface every source implements is :class:`~phaselabel.datasets.base.EpisodeSource`. This module
resolves the dataset-specific hooks of the generic readers: LeRobot folders are opened with every known
reference reader (:data:`REFERENCE_READERS`, e.g. BEHAVIOR-1K's annotation files).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from phaselabel.config import EpisodeConfig
from phaselabel.datasets import behavior, synthetic
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.lerobot import ReferenceReader, open_lerobot
from phaselabel.datasets.lerobot_meta import INFO_PATH
from phaselabel.datasets.mapping import load_mapping
from phaselabel.datasets.rlds import open_rlds
from phaselabel.episode import Episode
from phaselabel.errors import DatasetError

__all__ = ["REFERENCE_READERS", "SyntheticSource", "open_sample", "open_source", "sample_path"]

REFERENCE_READERS: Mapping[str, ReferenceReader] = {**behavior.READERS}
"""Every dataset-specific reader of LeRobot reference annotations, by mapping ``[[reference]]`` source."""


@dataclass
class SyntheticSource(EpisodeSource):
    """Scripted episodes with ground truth; ``items`` are ``(scenario, seed, fps)``."""

    name: str
    items: Sequence[tuple[str, int, float]]
    _last: tuple[int, synthetic.SyntheticEpisode] | None = field(default=None, init=False, repr=False)

    def indices(self) -> list[int]:
        return list(range(len(self.items)))

    def _generate(self, index: int) -> synthetic.SyntheticEpisode:
        if not 0 <= index < len(self.items):
            raise DatasetError(f"no episode {index} (have 0..{len(self.items) - 1})", dataset=self.name)
        if self._last is not None and self._last[0] == index:
            return self._last[1]  # load() and truth() of the same episode generate it once
        scenario, seed, fps = self.items[index]
        item = synthetic.generate(scenario, seed=seed, fps=fps, episode_index=index)
        self._last = (index, item)
        return item

    def load(self, index: int) -> Episode:
        return self._generate(index).episode

    def truth(self, index: int) -> synthetic.GroundTruth:
        return self._generate(index).truth


def _parse_synthetic(spec: str) -> SyntheticSource:
    body = spec.removeprefix("synthetic:")
    fps_values: tuple[float, ...] = (15.0, 30.0)
    fps = 15.0
    if "@" in body:
        body, fps_text = body.rsplit("@", 1)
        try:
            fps = float(fps_text.removesuffix("Hz").removesuffix("hz"))
        except ValueError:
            raise DatasetError(f"{spec!r}: frame rate {fps_text!r} is not a number") from None
        if fps <= 0:
            raise DatasetError(f"{spec!r}: frame rate must be positive")
        fps_values = (fps,)
    name, _, seed_text = body.partition(":")
    if name == "suite":
        return SyntheticSource(spec, synthetic.benchmark_suite(fps_values=fps_values))
    if name not in synthetic.SCENARIOS:
        raise DatasetError(f"{spec!r}: unknown scenario {name!r}; choose one of {', '.join(synthetic.SCENARIOS)}")
    try:
        seed = int(seed_text) if seed_text else 0
    except ValueError:
        raise DatasetError(f"{spec!r}: seed {seed_text!r} is not an integer") from None
    return SyntheticSource(spec, [(name, seed, fps)])


def open_source(
    spec: str, *, profile: str | None = None, mapping: str | Path | None = None, config: EpisodeConfig | None = None
) -> EpisodeSource:
    """Open a dataset named on the command line.

    Args:
        spec: a dataset folder, ``sample``, or a ``synthetic:`` name.
        profile: built-in field mapping for LeRobot folders (``galaxea``, ``behavior1k``, ``generic``).
        mapping: a field-mapping TOML file for LeRobot folders (instead of ``profile``).
        config: episode validation settings.

    Raises:
        DatasetError: the name is not a known source, or the folder is not a dataset.
    """
    if profile is not None and mapping is not None:
        raise DatasetError("give either --profile or --mapping, not both", dataset=spec)
    if spec == "sample":
        return open_sample(config=config)
    if spec.startswith("synthetic:"):
        if profile is not None or mapping is not None:
            raise DatasetError("--profile/--mapping apply to dataset folders, not to synthetic sources", dataset=spec)
        return _parse_synthetic(spec)
    root = Path(spec)
    if not root.exists():
        raise DatasetError(
            "no such dataset folder (give a LeRobot or RLDS folder, 'sample', or 'synthetic:SCENARIO[:SEED][@FPS]')",
            dataset=spec,
        )
    if (root / INFO_PATH).exists() or (root / INFO_PATH).parent.is_dir():
        fm = load_mapping(mapping) if mapping is not None else None
        return open_lerobot(root, mapping=fm, profile=profile, config=config, reference_readers=REFERENCE_READERS)
    builds = _rlds_builds(root)
    if builds:
        if profile is not None or mapping is not None:
            raise DatasetError(
                "--profile/--mapping apply to LeRobot folders; RLDS is read as Galaxea RLDS", dataset=spec
            )
        if len(builds) > 1:
            shown = ", ".join(str(b.relative_to(root)) for b in builds[:6])
            raise DatasetError(f"several RLDS builds below this folder ({shown}); name one of them", dataset=spec)
        return open_rlds(builds[0], config=config)
    raise DatasetError(
        "not a dataset folder: no meta/info.json (LeRobot) and no dataset_info.json or *.tfrecord* files (RLDS)",
        dataset=spec,
        field=INFO_PATH,
    )


def _rlds_builds(root: Path) -> list[Path]:
    """TFDS/RLDS build folders (holding ``dataset_info.json``) at ``root`` or up to two levels below it."""
    if not root.is_dir():
        return []
    found = [
        p.parent
        for pattern in ("dataset_info.json", "*/dataset_info.json", "*/*/dataset_info.json")
        for p in sorted(root.glob(pattern))
    ]
    if not found and any(root.glob("*.tfrecord*")):
        found = [root]
    return found


def sample_path() -> Path:
    """Folder of the bundled demo dataset (a small LeRobot v2.1 dataset in the Galaxea layout)."""
    return Path(__file__).resolve().parent.parent / "data" / "sample"


def open_sample(*, config: EpisodeConfig | None = None) -> EpisodeSource:
    """The bundled demo dataset, read with the ``galaxea`` profile."""
    root = sample_path()
    if not (root / INFO_PATH).exists():
        raise DatasetError(
            "the bundled sample is missing from this installation; reinstall phaselabel", dataset=str(root)
        )
    return open_lerobot(root, profile="galaxea", config=config, reference_readers=REFERENCE_READERS)


def describe(items: Sequence[tuple[str, int, float]]) -> list[str]:
    """Readable names of synthetic items."""
    return [f"{s}:{seed}@{fps:g}Hz" for s, seed, fps in items]
