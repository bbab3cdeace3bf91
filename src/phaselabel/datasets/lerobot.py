"""LeRobot datasets (v2.0/v2.1 and v3.0) as Episode records, through a field mapping (design §1, §6).

Layouts, as the LeRobot writer produces them (the metadata files and path templates are in
:mod:`phaselabel.datasets.lerobot_meta`):

* **v2.x** — one parquet file per episode at ``data_path`` and one mp4 per camera at ``video_path``.
* **v3.0** — many episodes per parquet file and per mp4; the episode metadata gives each episode's
  data file, global row range and, per camera, its mp4 and time window. A frame at parquet time
  ``t`` is at ``from_timestamp + t`` in the mp4.

Path templates come from ``meta/info.json`` unless the mapping overrides them (BEHAVIOR-1K).
:meth:`LeRobotDataset.load` reads only the columns the mapping needs; for v3.0 it reads only the
episode's rows (``episode_index`` filter, pruned by row-group statistics). Shape-[1] features may
be plain scalar columns or one-element lists; both are read.

This reader knows no dataset's own annotation format: a ``[[reference]]`` of the mapping whose
``source`` is not ``column`` (e.g. ``behavior_json``) is read by the :class:`ReferenceReader` given
for that source (:func:`phaselabel.datasets.source.open_source` passes every known one).

With a ``[kinematics]`` table in the mapping, an arm that has joint positions but no recorded
end-effector position gets ``{arm}_ee`` and ``{arm}_ee_quat`` by forward kinematics
(:mod:`phaselabel.kinematics`, design §2.6) and is segmented as ``arm_signal = "fk"``; the arm models are
built once per dataset (per worker process: they are not pickled) and reused for every episode.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping, Sequence
from difflib import get_close_matches
from pathlib import Path
from typing import Any, NoReturn, Protocol

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.compute as pc  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]

from phaselabel._shared.arrays import FloatArray
from phaselabel._shared.runs import value_runs
from phaselabel.config import EpisodeConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.lerobot_meta import (
    DEFAULT_CHUNKS_SIZE,
    V2_DATA_PATH,
    V2_VIDEO_PATH,
    V3_DATA_PATH,
    V3_VIDEO_PATH,
    EpisodeEntry,
    LazyStats,
    int_or_none,
    near_path,
    read_episodes,
    read_info,
    read_tasks,
)
from phaselabel.datasets.mapping import (
    STREAM_KINDS,
    Effector,
    FieldMapping,
    GripperSignal,
    KinematicsSection,
    ReferenceSpec,
    StreamShapeError,
    StreamSpec,
    builtin_profile,
    guess_mapping,
    mapping_fix,
)
from phaselabel.datasets.names import feature_names
from phaselabel.episode import ARMS, Arm, Episode, FrameSource, ReferenceAnnotation
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.kinematics import ArmKinematics, KinematicsError, build_arms, match_robot_type, poses_from_arms
from phaselabel.kinematics.model import import_pinocchio
from phaselabel.video import VideoFrameSource

__all__ = [
    "ARM_STREAMS",
    "SUPPORTED_VERSIONS",
    "AnnotationDocument",
    "LeRobotDataset",
    "ReferenceReader",
    "open_lerobot",
]

log = logging.getLogger(__name__)

#: The streams one of which a run needs (an arm's motion signal); a mapped one whose column is absent is an error.
#: Every other stream, reference column and camera is optional: when absent it is a warning (once per dataset)
#: and a note in the episode's ``repairs`` (written to phases.json).
ARM_STREAMS: tuple[str, ...] = ("left_ee", "right_ee", "left_arm_q", "right_arm_q")


#: ``codebase_version`` values this reader understands.
SUPPORTED_VERSIONS: tuple[str, ...] = ("v2.0", "v2.1", "v3.0")


class AnnotationDocument(Protocol):
    """A parsed per-episode annotation file: what a :class:`ReferenceReader` returns."""

    @property
    def object_ids(self) -> tuple[str, ...]:
        """The object ids the annotations name, first appearance first."""
        ...

    def to_reference(self, timestamps: FloatArray, fps: float) -> list[ReferenceAnnotation]:
        """The annotations as reference intervals of an episode with these (T,) timestamps, seconds, at ``fps`` Hz."""
        ...


class ReferenceReader(Protocol):
    """Reads one episode's annotation file for a ``[[reference]]`` whose ``source`` is not ``column``.

    The mapping names the reader by that ``source`` (e.g. ``behavior_json``);
    :func:`~phaselabel.datasets.source.open_source` passes every known reader.

    Raises:
        DatasetError: the file cannot be read or parsed (the episode then loads without it).
    """

    def __call__(self, path: Path, spec: ReferenceSpec) -> AnnotationDocument: ...


# ---------------------------------------------------------------------- column conversion
class _ColumnError(ValueError):
    """A column cannot be turned into numbers."""


def _matrix(column: pa.ChunkedArray | pa.Array) -> FloatArray:
    """(T, w) float64 values of a fixed-size-list, list or scalar numeric column (nulls -> NaN)."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    typ = arr.type
    n = len(arr)
    if pa.types.is_fixed_size_list(typ) or pa.types.is_list(typ) or pa.types.is_large_list(typ):
        valid = np.asarray(arr.is_valid().to_numpy(zero_copy_only=False), dtype=bool)
        if pa.types.is_fixed_size_list(typ):
            width = int(typ.list_size)
        else:
            lengths = np.asarray(pc.list_value_length(arr).fill_null(-1).to_numpy(zero_copy_only=False))
            distinct = sorted({int(v) for v in lengths[valid]})
            if len(distinct) > 1:
                raise _ColumnError(f"its lists have different lengths ({', '.join(map(str, distinct[:5]))})")
            width = distinct[0] if distinct else 0
        value_type = typ.value_type
        if not (pa.types.is_integer(value_type) or pa.types.is_floating(value_type) or pa.types.is_boolean(value_type)):
            raise _ColumnError(f"holds lists of {value_type}, not numbers")
        flat = pc.list_flatten(arr)
        values = np.asarray(pc.cast(flat, pa.float64()).to_numpy(zero_copy_only=False), dtype=np.float64)
        out = np.full((n, width), np.nan)
        if values.size != int(valid.sum()) * width:
            raise _ColumnError(f"has {values.size} values for {int(valid.sum())} rows of width {width}")
        out[valid] = values.reshape(-1, width) if width else out[valid]
        return out
    if pa.types.is_integer(typ) or pa.types.is_floating(typ) or pa.types.is_boolean(typ):
        values = np.asarray(pc.cast(arr, pa.float64()).to_numpy(zero_copy_only=False), dtype=np.float64)
        return values.reshape(n, 1)
    raise _ColumnError(f"has type {typ}, not numbers or fixed-size lists of numbers")


def _scalars(column: pa.ChunkedArray) -> list[object]:
    """Per-frame values of an annotation column; one-element lists are unwrapped."""
    out: list[object] = []
    for v in column.to_pylist():
        if isinstance(v, list):
            v = v[0] if len(v) == 1 else tuple(v)
        out.append(v)
    return out


def _similar(name: str, available: Sequence[str]) -> list[str]:
    close = get_close_matches(name, available, n=5, cutoff=0.5)
    stem = name.rsplit(".", 1)[0]
    prefix = [c for c in available if c.startswith(stem) and c not in close]
    return (close + prefix)[:8]


def _format(template: str, what: str, name: str, episode: int, **values: object) -> str:
    try:
        return template.format(**values)
    except (KeyError, IndexError, ValueError) as exc:
        raise DatasetError(
            f"cannot fill the {what} template {template!r}: {exc!r} (fields available: {', '.join(values)})",
            dataset=name,
            episode=episode,
            field=what,
        ) from None


# ---------------------------------------------------------------------- the dataset
class LeRobotDataset(EpisodeSource):
    """A LeRobot dataset folder read through a :class:`FieldMapping`.

    Use :func:`open_lerobot` to create one. Episodes load independently: a bad episode raises
    its own :class:`DatasetError`/:class:`EpisodeError` and does not affect the others.

    Attributes:
        name: the dataset name used in messages (the folder name).
        root: the dataset folder.
        info: the parsed ``meta/info.json``.
        version: ``codebase_version`` (one of :data:`SUPPORTED_VERSIONS`).
        mapping: the field mapping in use.
        notes: guesses made for the mapping and other remarks, human-readable.
        reference_readers: per reference ``source`` other than ``column``, the reader of its annotation files.
    """

    def __init__(
        self,
        *,
        root: Path,
        name: str,
        info: Mapping[str, Any],
        version: str,
        fps: float,
        mapping: FieldMapping,
        notes: Sequence[str],
        episodes: Mapping[int, EpisodeEntry],
        tasks: Mapping[int, str],
        config: EpisodeConfig | None,
        reference_readers: Mapping[str, ReferenceReader] | None = None,
    ) -> None:
        self.name = name
        self.root = root
        self.info = dict(info)
        self.version = version
        self._fps = fps
        self.mapping = mapping
        self.notes = list(notes)
        self._episodes = dict(episodes)
        self._tasks = dict(tasks)
        self.config = config or EpisodeConfig()
        self._features: Mapping[str, Any] = info.get("features") or {}
        self._stats = LazyStats(root)
        self._lock = threading.Lock()
        self._warned: set[str] = set()  # keys of the once-per-dataset warnings already given
        self._path_fixes: dict[str, str] = {}  # folder named in info.json -> the near-named folder that exists
        for cam, key in mapping.cameras.items():
            feat = self._features.get(key)
            if not (isinstance(feat, Mapping) and feat.get("dtype") == "video"):
                note = f"camera {cam}: {key} is not a video feature of this dataset; not used"
                self.notes.append(note)
                log.warning("%s: %s", name, note)
        self.reference_readers = dict(reference_readers or {})
        self._unread: dict[str, str] = {}  # reference source without a reader -> its note, warned on first load
        for source in dict.fromkeys(r.source for r in mapping.reference if r.source != "column"):
            if source not in self.reference_readers:
                note = (
                    f"reference {source}: no reader given, so these annotations are not read "
                    "(phaselabel.datasets.source.open_source passes every known reader)"
                )
                self.notes.append(note)
                self._unread[source] = note
        # forward kinematics: the robot ("auto" resolved through robot_type; None: arms stay on joints) and, per
        # arm joint names, the arm models, built on first use and dropped when pickled
        self._fk_robot = self._kinematics_robot(mapping.kinematics)
        self._fk_arms: dict[tuple[tuple[Arm, tuple[str, ...]], ...], dict[Arm, ArmKinematics]] = {}

    def _warn_once(self, key: str, note: str, *, level: int = logging.WARNING) -> None:
        """Log ``note`` and add it to :attr:`notes`, the first time ``key`` comes up in this dataset."""
        with self._lock:
            if key in self._warned:
                return
            self._warned.add(key)
            self.notes = [*self.notes, note]
        log.log(level, "%s: %s", self.name, note)

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the lock: a dataset object travels to batch worker processes by pickling."""
        state = dict(self.__dict__)
        del state["_lock"]
        state["_fk_arms"] = {}  # pinocchio models: rebuilt in the worker on first use
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ listing
    @property
    def fps(self) -> float:
        """Frame rate from ``meta/info.json``, Hz."""
        return self._fps

    def indices(self) -> list[int]:
        """Episode indices listed in the metadata, ascending."""
        return sorted(self._episodes)

    def entry(self, index: int) -> EpisodeEntry:
        """The metadata entry of one episode.

        Raises:
            DatasetError: the episode is not in the dataset.
        """
        try:
            return self._episodes[index]
        except KeyError:
            have = self.indices()
            span = f"indices {have[0]}..{have[-1]}" if have else "none"
            raise DatasetError(
                f"no episode {index} in the dataset ({len(have)} episodes, {span})",
                dataset=self.name,
                episode=index,
                field="episode_index",
            ) from None

    # ------------------------------------------------------------------ paths
    @property
    def chunks_size(self) -> int:
        """Episodes per chunk (``episode_chunk = episode_index // chunks_size``)."""
        size = self.mapping.paths.chunks_size or int_or_none(self.info.get("chunks_size"))
        return size if size and size > 0 else DEFAULT_CHUNKS_SIZE

    def _template_fields(self, e: EpisodeEntry) -> dict[str, object]:
        return {"episode_index": e.index, "episode_chunk": e.index // self.chunks_size}

    def data_path(self, index: int) -> Path:
        """The parquet file holding an episode's frames.

        The template comes from ``meta/info.json``; a mapping's ``paths`` (then LeRobot's default) serve when
        the file it names does not exist.
        """
        e = self.entry(index)
        fields = self._template_fields(e)
        if self.version == "v3.0":
            templates = [self.info.get("data_path"), self.mapping.paths.data, V3_DATA_PATH]
            if e.data_chunk is None or e.data_file is None:
                raise DatasetError(
                    "the episode metadata gives no data/chunk_index and data/file_index",
                    dataset=self.name,
                    episode=index,
                    field="meta/episodes",
                )
            fields.update(chunk_index=e.data_chunk, file_index=e.data_file)
        else:
            templates = [self.info.get("data_path"), self.mapping.paths.data, V2_DATA_PATH]
            fields["chunk_index"] = fields["episode_chunk"]
        return self._first_existing(templates, "data_path", index, fields)

    def video_path(self, index: int, video_key: str) -> tuple[Path, float, float | None]:
        """The mp4 holding a camera's frames of an episode, the episode's start in it and its duration, s.

        Raises:
            DatasetError: v3.0 metadata has no location for this camera and episode.
        """
        e = self.entry(index)
        fields = self._template_fields(e)
        fields["video_key"] = video_key
        if self.version == "v3.0":
            templates = [self.info.get("video_path"), self.mapping.paths.video, V3_VIDEO_PATH]
            loc = e.videos.get(video_key)
            if loc is None:
                raise DatasetError(
                    f"the episode metadata gives no videos/{video_key}/chunk_index and file_index",
                    dataset=self.name,
                    episode=index,
                    field=video_key,
                )
            fields.update(chunk_index=loc.chunk_index, file_index=loc.file_index)
            offset, duration = loc.from_s, (loc.to_s - loc.from_s if loc.to_s is not None else None)
        else:
            templates = [self.info.get("video_path"), self.mapping.paths.video, V2_VIDEO_PATH]
            fields["chunk_index"] = fields["episode_chunk"]
            offset, duration = 0.0, None
        if duration is None and e.length:
            duration = e.length / self.fps
        return self._first_existing(templates, "video_path", index, fields), offset, duration

    def _first_existing(self, templates: list[object], key: str, index: int, fields: dict[str, object]) -> Path:
        """The path from the first template (info.json, then the mapping, then LeRobot's default) whose file exists.

        When none exists, the path of the first template is returned, so the error names what info.json says.
        """
        paths = [self.root / _format(str(t), key, self.name, index, **fields) for t in dict.fromkeys(templates) if t]
        return next((p for p in paths if p.exists()), paths[0])

    def annotation_path(self, index: int) -> Path | None:
        """The per-episode annotation file (BEHAVIOR-1K), if the mapping or info.json names a template."""
        template = self.mapping.paths.annotation or self.info.get("annotation_path")
        if not template:
            return None
        e = self.entry(index)
        return self.root / _format(str(template), "annotation_path", self.name, index, **self._template_fields(e))

    # ------------------------------------------------------------------ loading
    def _episode_id(self, index: int) -> str:
        return f"{self.name}/episode_{index:06d}"

    def _schema_names(self, path: Path, rel: str, index: int) -> list[str]:
        try:
            return list(pq.read_schema(path).names)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(
                f"cannot read parquet file {rel} (truncated or corrupt?): {exc}",
                dataset=self.name,
                episode=index,
                field=rel,
            ) from None

    def _missing_column(self, index: int, rel: str, what: str, wanted: Sequence[str], names: Sequence[str]) -> NoReturn:
        similar = sorted({s for w in wanted for s in _similar(w, names)})
        raise DatasetError(
            f"{what}: column {' / '.join(repr(w) for w in wanted)} not in {rel}"
            + (f"; similar columns: {', '.join(similar)}" if similar else f"; columns: {', '.join(names)}"),
            dataset=self.name,
            episode=index,
            field=wanted[0],
            fix=f"correct '{what}' in the field mapping ({self.mapping.origin or self.mapping.name})",
        )

    def _read_rows(self, path: Path, rel: str, e: EpisodeEntry, columns: list[str], names: Sequence[str]) -> pa.Table:
        filters: list[tuple[str, str, int]] | None = None
        if self.version == "v3.0":
            if "episode_index" in names:
                filters = [("episode_index", "==", e.index)]
            elif "index" in names and e.from_index is not None and e.to_index is not None:
                filters = [("index", ">=", e.from_index), ("index", "<", e.to_index)]
            else:
                raise DatasetError(
                    f"{rel} packs several episodes but has no episode_index or index column",
                    dataset=self.name,
                    episode=e.index,
                    field="episode_index",
                )
        try:
            table = pq.read_table(path, columns=columns, filters=filters)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(
                f"cannot read parquet file {rel} (truncated or corrupt?): {exc}",
                dataset=self.name,
                episode=e.index,
                field=rel,
            ) from None
        if table.num_rows == 0:
            raise DatasetError(
                f"{rel} has no rows of this episode", dataset=self.name, episode=e.index, field="episode_index"
            )
        if e.length is not None and table.num_rows != e.length:
            log.warning(
                "%s episode %d: %s has %d rows, the metadata says length %d",
                self.name,
                e.index,
                rel,
                table.num_rows,
                e.length,
            )
        return table

    def read_columns(self, index: int, columns: Sequence[str]) -> dict[str, FloatArray]:
        """Raw (T, w) values of some numeric columns of one episode, whatever the mapping says (for inspection).

        Columns not in the episode's data file, or not numeric, are left out of the result.

        Raises:
            DatasetError: the episode is not in the dataset, or its data file is missing or unreadable.
        """
        e = self.entry(index)
        path = self.data_path(index)
        rel = path.relative_to(self.root).as_posix() if path.is_relative_to(self.root) else str(path)
        if not path.is_file():
            raise DatasetError(f"data file {rel} is missing", dataset=self.name, episode=index, field=rel)
        names = self._schema_names(path, rel, index)
        wanted = [c for c in dict.fromkeys(columns) if c in names]
        if not wanted:
            return {}
        table = self._read_rows(path, rel, e, wanted, names)
        out: dict[str, FloatArray] = {}
        for col in wanted:
            try:
                out[col] = _matrix(table[col])
            except _ColumnError:
                continue
        return out

    def load(self, index: int) -> Episode:
        """Load one episode as a validated :class:`Episode`.

        Raises:
            DatasetError: the episode is not in the dataset; its data file is missing, truncated or
                corrupt; a mapped column is absent (similar columns are listed) or has the wrong width.
            EpisodeError: the values are malformed (NaN runs, non-increasing timestamps, gripper
                outside its range, …), naming the episode (``dataset/episode_NNNNNN``) and stream.
        """
        e = self.entry(index)
        path = self.data_path(index)
        rel = path.relative_to(self.root).as_posix() if path.is_relative_to(self.root) else str(path)
        if not path.is_file():
            raise DatasetError(f"data file {rel} is missing", dataset=self.name, episode=index, field=rel)
        names = self._schema_names(path, rel, index)
        notes: list[str] = []
        chosen: dict[str, tuple[str, StreamSpec]] = {}
        for stream, spec in self.mapping.streams().items():
            col = next((c for c in spec.candidates if c in names), None)
            if col is None:
                if stream in ARM_STREAMS and not spec.optional:
                    self._missing_column(index, rel, stream, spec.candidates, names)
                self._absent(stream, spec, rel, notes)
                continue
            chosen[stream] = (col, spec)
        for arm in ("left", "right"):
            if not any(f"{arm}_{s}" in chosen for s in ("ee", "arm_q")):
                for s in (f"{arm}_gripper", f"{arm}_gripper_state"):
                    if chosen.pop(s, None) is not None:
                        notes.append(f"{s}: not loaded, the {arm} arm has no motion signal in this episode")
        ref_specs = []
        for r in (r for r in self.mapping.reference if r.source == "column"):
            if r.column in names:
                ref_specs.append(r)
                continue
            self._warn_once(
                f"reference:{r.column}",
                f"reference {r.level}: column {r.column!r} is not in the data (e.g. {rel}); "
                "episodes without it load without these annotations",
            )
            notes.append(f"reference {r.level}: column {r.column} absent; not read")
        columns = list(
            dict.fromkeys(
                (["timestamp"] if "timestamp" in names else [])
                + [c for c, _ in chosen.values()]
                + [str(r.column) for r in ref_specs]
            )
        )
        table = self._read_rows(path, rel, e, columns, names)
        timestamps = self._timestamps(table, index, rel)
        streams, effectors = self._streams(table, chosen, index, notes)
        arm_kinematics = self._forward_kinematics(streams, chosen, index, notes)
        n = table.num_rows
        frame_times = timestamps if timestamps is not None else np.arange(n, dtype=np.float64) / self.fps
        reference = self._column_references(table, ref_specs, frame_times)
        objects = list(self.mapping.objects.names)
        for spec_ref in self.mapping.reference:
            if spec_ref.source != "column":
                refs, objs = self._file_references(index, spec_ref, frame_times)
                reference.extend(refs)
                if self.mapping.objects.from_annotation:
                    objects.extend(objs)
        reference.sort(key=lambda r: (r.start_s, r.level, r.end_s))
        return Episode.build(
            episode_id=self._episode_id(index),
            fps=self.fps,
            timestamps=timestamps,
            n_frames=n,
            episode_index=index,
            config=self.config,
            cameras=self._cameras(e, n, notes),
            task=self._task_text(e, reference),
            objects=list(dict.fromkeys(objects)),
            reference=reference,
            source=f"LeRobot {self.version} {self.root} episode {index} (mapping: {self.mapping.origin})",
            notes=notes,
            arm_kinematics=arm_kinematics,
            **effectors,
            **streams,
        )

    # ------------------------------------------------------------------ forward kinematics
    def _kinematics_robot(self, section: KinematicsSection | None) -> str | None:
        """The robot description the mapping's ``[kinematics]`` names, ``"auto"`` resolved through ``robot_type``.

        Returns ``None`` (arms stay on their joints; a warning and a note say why) when ``"auto"`` finds no
        unambiguous description, or when the mapping has no ``[kinematics]``.

        Raises:
            MissingExtraError: the ``kinematics`` extra (pinocchio) is not installed.
        """
        if section is None:
            return None
        robot = section.robot
        if section.auto:
            match = match_robot_type(str(self.info.get("robot_type") or ""))
            if match.robot is None:
                self._warn_once(
                    "kinematics",
                    f"kinematics: robot = 'auto', but {match.reason}; arms without an end-effector position are "
                    "segmented on their joints (name the robot in [kinematics] robot)",
                )
                return None
            self._warn_once("kinematics", f"kinematics: robot = 'auto': {match.reason}")
            robot = match.robot
        import_pinocchio()  # a missing extra fails when the dataset is opened, not on its first episode
        return robot

    def _joint_names(self, column: str, spec: StreamSpec, k: int) -> tuple[str, ...]:
        """The ``meta/info.json`` names of a joint stream's k selected values, else ``column[i]`` per position."""
        feat = self._features.get(column)
        names = feature_names(feat.get("names")) if isinstance(feat, Mapping) else None
        if names is not None:
            try:
                chosen = spec.indices(len(names), names)
            except StreamShapeError:
                chosen = []
            if len(chosen) == k:
                return tuple(names[i] for i in chosen)
        start = spec.slice[0] if spec.slice is not None else 0
        return tuple(f"{column}[{start + j}]" for j in range(k))

    def _arm_models(self, joints: tuple[tuple[Arm, tuple[str, ...]], ...], index: int) -> dict[Arm, ArmKinematics]:
        """The arm models for these (arm, dataset joint names), built once per dataset and process."""
        with self._lock:
            arms = self._fk_arms.get(joints)
        if arms is not None:
            return arms
        section, robot = self.mapping.kinematics, self._fk_robot
        assert section is not None and robot is not None
        try:
            built = build_arms(section.spec(robot), dict(joints))
        except KinematicsError as exc:
            raise DatasetError(
                f"forward kinematics with robot {robot!r}: {exc.problem}",
                dataset=self.name,
                episode=index,
                field="kinematics",
                fix=exc.fix or f"correct [kinematics] in the field mapping ({self.mapping.origin})",
            ) from None
        with self._lock:
            arms = self._fk_arms.setdefault(joints, built)
        for arm, kinematics in arms.items():
            pairs = ", ".join(f"{d} -> {m}" for d, m in kinematics.match.as_dict().items())
            self._warn_once(
                f"kinematics:{arm}:{joints}",
                f"kinematics: {arm} arm end-effector poses by forward kinematics of {robot}: {kinematics.ee_frame} "
                f"in {kinematics.reference_frame}; joints {pairs}",
                level=logging.INFO,
            )
        return arms

    def _forward_kinematics(
        self, streams: dict[str, Any], chosen: Mapping[str, tuple[str, StreamSpec]], index: int, notes: list[str]
    ) -> dict[Arm, dict[str, object]]:
        """Fill ``{arm}_ee``/``{arm}_ee_quat`` of the arms with joints but no recorded position; their provenance.

        Raises:
            DatasetError: the joints cannot be matched to the model, or their values leave its limits
                (degrees recorded as radians): naming the episode, the stream and the joint, with the fix.
        """
        if self.mapping.kinematics is None:
            return {}
        wanted = [arm for arm in ARMS if f"{arm}_arm_q" in streams and f"{arm}_ee" not in streams]
        if not wanted:
            return {}
        if self._fk_robot is None:
            notes.append(
                f"kinematics: no robot description for this dataset; {' and '.join(wanted)} arm(s) segmented on "
                "their joints"
            )
            return {}
        joints = tuple(
            (arm, self._joint_names(*chosen[f"{arm}_arm_q"], k=streams[f"{arm}_arm_q"].shape[1])) for arm in wanted
        )
        arms = self._arm_models(joints, index)
        out: dict[Arm, dict[str, object]] = {}
        for arm in wanted:
            stream, (col, spec) = f"{arm}_arm_q", chosen[f"{arm}_arm_q"]
            try:
                poses = poses_from_arms({arm: arms[arm]}, {arm: streams[stream]}).arms[arm]
            except KinematicsError as exc:
                raise DatasetError(
                    f"{stream} <- {spec.describe(col)}: forward kinematics with robot {self._fk_robot!r}: "
                    f"{exc.problem}",
                    dataset=self.name,
                    episode=index,
                    field=col,
                    fix=exc.fix,
                ) from None
            if f"{arm}_ee_quat" in streams:
                notes.append(f"{arm}_ee_quat: replaced by the forward-kinematics orientation (no recorded position)")
            streams[f"{arm}_ee"], streams[f"{arm}_ee_quat"] = poses.positions, poses.quaternions
            out[arm] = poses.provenance
            notes.append(
                f"{arm}_ee: forward kinematics of {stream} ({poses.provenance['robot']}: "
                f"{poses.provenance['ee_frame']} in {poses.provenance['reference_frame']})"
            )
        return out

    def _absent(self, stream: str, spec: StreamSpec, rel: str, notes: list[str]) -> None:
        """An optional stream's column is not in the data: warn once (``optional = true``: log info) and note it."""
        cols = " / ".join(repr(c) for c in spec.candidates)
        self._warn_once(
            f"stream:{stream}",
            f"{stream}: column {cols} is not in the data (e.g. {rel}); episodes load without {stream}",
            level=logging.INFO if spec.optional else logging.WARNING,
        )
        notes.append(f"{stream}: column {' / '.join(spec.candidates)} absent; not loaded")

    def _column_names(self, column: str, width: int) -> list[str] | None:
        """The column's ``names`` from ``meta/info.json`` when there is one per value."""
        feat = self._features.get(column)
        names = feature_names(feat.get("names")) if isinstance(feat, Mapping) else None
        return names if names is not None and len(names) == width else None

    def _column_stats(self, column: str, width: int) -> tuple[list[float], list[float]] | None:
        """``(min, max)`` per value of a column from ``meta/stats.json`` (or the episode statistics), if there."""
        try:
            entry = self._stats.get(column)
        except DatasetError:
            return None
        if not isinstance(entry, Mapping) or entry.get("min") is None or entry.get("max") is None:
            return None
        try:
            lo = np.asarray(entry["min"], dtype=np.float64).reshape(-1)
            hi = np.asarray(entry["max"], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return None
        if lo.shape != (width,) or hi.shape != (width,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            return None
        return [float(v) for v in lo], [float(v) for v in hi]

    def _streams(
        self, table: pa.Table, chosen: Mapping[str, tuple[str, StreamSpec]], index: int, notes: list[str]
    ) -> tuple[dict[str, Any], dict[str, Effector]]:
        """The Episode streams (SI units, grippers normalised) and each arm's effector, from the rows read."""
        matrices: dict[str, FloatArray] = {}
        streams: dict[str, Any] = {}
        signals: dict[str, GripperSignal] = {}
        effectors: dict[str, Effector] = {}
        for stream, (col, spec) in chosen.items():  # STREAMS order: a command comes before its state
            if col not in matrices:
                try:
                    matrices[col] = _matrix(table[col])
                except _ColumnError as exc:
                    raise DatasetError(
                        f"{stream}: column {col!r} {exc}", dataset=self.name, episode=index, field=col
                    ) from None
            values = matrices[col]
            width = values.shape[1]
            try:
                if STREAM_KINDS[stream] in ("gripper", "gripper_state"):
                    signal = spec.gripper_signal(
                        stream,
                        values,
                        names=self._column_names(col, width),
                        stats=self._column_stats(col, width),
                        command=signals.get(stream.removesuffix("_state")),
                    )
                    signals[stream] = signal
                    streams[stream] = signal.values
                    arm = stream.split("_", 1)[0]
                    if not stream.endswith("_state") or f"{arm}_effector" not in effectors:
                        effectors[f"{arm}_effector"] = signal.effector
                    self._note_ends(stream, spec, col, signal, notes)
                else:
                    streams[stream] = spec.extract(stream, values, names=self._column_names(col, width))
            except StreamShapeError as exc:
                raise DatasetError(
                    f"{stream} <- {spec.describe(col)}: {exc}",
                    dataset=self.name,
                    episode=index,
                    field=col,
                    fix=f"check 'slice'/'names'/'width' of [{stream}] in the field mapping ({self.mapping.origin})",
                ) from None
        return streams, effectors

    def _note_ends(self, stream: str, spec: StreamSpec, col: str, signal: GripperSignal, notes: list[str]) -> None:
        """Say where a multi-value gripper's ends came from when the mapping did not give them."""
        ends = signal.ends
        if ends is None or ends.source == "mapping":
            return
        k = len(ends.closed)
        at = spec.open_at or "max"
        where = {
            "statistics": f"meta/stats.json min/max of {col}",
            "episode": "each episode's own range (no closed/open in the mapping, no meta/stats.json)",
            "command": "the command's ends (the same joints)",
        }[ends.source]
        self._warn_once(
            f"ends:{stream}",
            f"{stream} <- {spec.describe(col)}: the {k} values' closed/open ends from {where}; open at {at} (assumed)",
            level=logging.WARNING if ends.source == "episode" else logging.INFO,
        )
        if ends.source == "episode":
            notes.append(f"{stream}: ends of its {k} values from this episode's range (open at {at}, assumed)")
        if ends.flat:
            flat = [signal.names[i] if signal.names else str(i) for i in ends.flat]
            notes.append(f"{stream}: value(s) {', '.join(flat)} never move (closed = open); left out of the closure")

    def _timestamps(self, table: pa.Table, index: int, rel: str) -> FloatArray | None:
        if "timestamp" not in table.column_names:
            log.warning("%s episode %d: %s has no timestamp column; using frame / fps", self.name, index, rel)
            return None
        try:
            ts = _matrix(table["timestamp"])
        except _ColumnError as exc:
            raise DatasetError(f"timestamp column {exc}", dataset=self.name, episode=index, field="timestamp") from None
        if ts.shape[1] != 1:
            raise DatasetError(
                f"timestamp has {ts.shape[1]} values per frame, expected 1",
                dataset=self.name,
                episode=index,
                field="timestamp",
            )
        return np.asarray(ts[:, 0], dtype=np.float64)

    def _text(self, value: object, spec: ReferenceSpec) -> str | None:
        if value is None:
            return None
        if spec.lookup == "tasks":
            key = int_or_none(value)
            if key is None or key not in self._tasks:
                log.warning("%s: %s value %r is not a task index of the task table", self.name, spec.column, value)
                text = f"{spec.column} {value}"
            else:
                text = self._tasks[key]
        else:
            text = str(value)
        if spec.split:
            text = text.rpartition(spec.split)[2]  # the part after the last separator (all of it without one)
        ignored = {i.strip().lower() for i in spec.ignore}
        return None if text.strip().lower() in ignored else text.strip()

    def _column_references(
        self, table: pa.Table, specs: Sequence[ReferenceSpec], times: FloatArray
    ) -> list[ReferenceAnnotation]:
        out: list[ReferenceAnnotation] = []
        n = int(times.shape[0])
        end_time = float(times[-1] + 1.0 / self.fps) if n else 0.0
        for spec in specs:
            runs: list[tuple[int, int, str]] = []
            values = _scalars(table[str(spec.column)])
            starts, ends = value_runs(np.fromiter(values, dtype=object, count=len(values)))
            for start, end in zip(starts.tolist(), ends.tolist(), strict=True):
                value = values[start]
                text = self._text(value, spec)
                if text is None:
                    continue
                if runs and runs[-1][1] == start and runs[-1][2] == text:
                    runs[-1] = (runs[-1][0], end, text)
                else:
                    runs.append((start, end, text))
            for start, end, text in runs:
                out.append(
                    ReferenceAnnotation(
                        start_s=float(times[start]),
                        end_s=float(times[end]) if end < n else end_time,
                        text=text,
                        level=spec.level,
                    )
                )
        return out

    def _file_references(
        self, index: int, spec: ReferenceSpec, times: FloatArray
    ) -> tuple[list[ReferenceAnnotation], list[str]]:
        """The references and object ids of the episode's annotation file, read by the reader of ``spec.source``."""
        reader = self.reference_readers.get(spec.source)
        if reader is None:
            note = self._unread.pop(spec.source, None)
            if note is not None:
                log.warning("%s: %s", self.name, note)
            return [], []
        path = self.annotation_path(index)
        if path is None:
            log.warning(
                "%s: a %s reference needs paths.annotation (or info.json annotation_path)", self.name, spec.source
            )
            return [], []
        if not path.is_file():
            log.info("%s episode %d: no annotation file %s", self.name, index, path)
            return [], []
        try:
            parsed = reader(path, spec)
        except DatasetError as exc:
            log.warning("%s episode %d: annotations not used: %s", self.name, index, exc)
            return [], []
        return parsed.to_reference(times, self.fps), list(parsed.object_ids)

    def _task_text(self, e: EpisodeEntry, reference: Sequence[ReferenceAnnotation]) -> str:
        level = self.mapping.task.from_level
        if level is not None:
            text = next((r.text for r in reference if r.level == level), "")
            if text:
                return text
        return "; ".join(dict.fromkeys(t for t in e.tasks if t.strip()))

    def _video_fps(self, key: str) -> float:
        feat = self._features.get(key)
        if isinstance(feat, Mapping):
            for block in (feat.get("info"), feat.get("video_info")):
                if isinstance(block, Mapping) and block.get("video.fps"):
                    return float(block["video.fps"])
        videos = self.info.get("videos")
        if isinstance(videos, Mapping) and isinstance(videos.get(key), Mapping) and videos[key].get("video.fps"):
            return float(videos[key]["video.fps"])
        return self.fps

    def _cameras(self, e: EpisodeEntry, n_frames: int, notes: list[str]) -> dict[str, FrameSource]:
        """The mapped cameras whose video exists; a missing one is a warning once per camera and a note."""
        pairs = [
            (cam, key)
            for cam, key in self.mapping.cameras.items()
            if isinstance(self._features.get(key), Mapping) and self._features[key].get("dtype") == "video"
        ]
        cams: dict[str, FrameSource] = {}
        for cam, key in pairs:
            try:
                path, offset, duration = self.video_path(e.index, key)
            except DatasetError as exc:
                self._warn_once(f"camera:{cam}", f"camera {cam}: {exc.problem}; episodes without it load without it")
                notes.append(f"camera {cam}: no video location in the episode metadata; not used")
                continue
            if not path.is_file():
                path = self._near_video(path)
            if not path.is_file():
                rel = path.relative_to(self.root).as_posix() if path.is_relative_to(self.root) else str(path)
                self._warn_once(
                    f"camera:{cam}",
                    f"camera {cam}: video {rel} (and maybe others) is missing; episodes without it load without it",
                )
                notes.append(f"camera {cam}: video {rel} missing; not used")
                continue
            cams[cam] = VideoFrameSource(
                path,
                fps=self._video_fps(key),
                offset_s=offset,
                duration_s=duration if duration is not None else n_frames / self.fps,
                dataset=self.name,
                episode=e.index,
                key=key,
            )
        return cams

    def _near_video(self, path: Path) -> Path:
        """The video at ``path``, or at the same place with near-named folders (``video/`` for ``videos/``).

        Each folder substituted is a warning, once per dataset, naming the folder found; ``path`` itself
        is returned when nothing near exists.
        """
        if not path.is_relative_to(self.root):
            return path
        rel = path.relative_to(self.root).as_posix()
        with self._lock:
            fixes = dict(self._path_fixes)
        for wrong, right in sorted(fixes.items(), key=lambda kv: -len(kv[0])):
            if rel.startswith(wrong + "/"):
                rel = right + rel[len(wrong) :]
        fixed = self.root / rel
        if fixed.is_file():
            return fixed
        found = near_path(self.root, rel)
        if found is None:
            return path
        found_path, substitutions = found
        for wrong, right in substitutions:
            with self._lock:
                self._path_fixes[wrong] = right
            self._warn_once(
                f"folder:{wrong}",
                f"video_path in meta/info.json leads to {wrong}/, which does not exist; the videos are read from "
                f"{right}/ (the folder found)",
            )
        return found_path

    # ------------------------------------------------------------------ description
    def describe(self) -> str:
        """Version, frame rate, episodes, the features used and every guess, as readable lines."""
        idx = self.indices()
        frames = self.info.get("total_frames")
        lines = [
            f"LeRobot dataset {self.name!r} ({self.version}) at {self.root}",
            f"  robot: {self.info.get('robot_type') or 'unknown'}; fps {self.fps:g}; "
            f"{len(idx)} episodes"
            + (f" ({idx[0]}..{idx[-1]})" if idx else "")
            + (f"; {frames} frames" if frames is not None else ""),
            f"  mapping: {self.mapping.name} ({self.mapping.origin or 'given'})",
            "  streams:",
        ]
        for stream, spec in self.mapping.streams().items():
            lines.append(f"    {stream} <- {spec.describe()}" + (" (optional)" if spec.optional else ""))
        cams = self.mapping.cameras.items()
        lines.append("  cameras: " + (", ".join(f"{c} <- {k}" for c, k in cams) if cams else "none"))
        refs = [
            f"{r.level} <- {r.column}" if r.source == "column" else f"{', '.join(r.keys.values())} <- annotation JSON"
            for r in self.mapping.reference
        ]
        lines.append("  reference: " + (", ".join(refs) if refs else "none"))
        if self.mapping.kinematics is not None:
            robot = self.mapping.kinematics.robot
            lines.append(
                f"  kinematics: {self._fk_robot or 'none (arms stay on their joints)'}"
                + (f" (robot = {robot!r})" if self._fk_robot != robot else "")
            )
        if self.notes:
            lines.append("  guesses and notes:")
            lines.extend(f"    - {n}" for n in self.notes)
        return "\n".join(lines)


def open_lerobot(
    root: str | Path,
    *,
    mapping: FieldMapping | None = None,
    profile: str | None = None,
    config: EpisodeConfig | None = None,
    reference_readers: Mapping[str, ReferenceReader] | None = None,
) -> LeRobotDataset:
    """Open a LeRobot dataset folder (v2.0, v2.1 or v3.0).

    Args:
        root: the dataset folder (holding ``meta/info.json``).
        mapping: the field mapping to use.
        profile: a built-in profile name instead (``galaxea``, ``behavior1k``, ``generic``).
            Without either, the ``generic`` profile guesses the mapping from feature names.
        config: episode validation settings.
        reference_readers: per ``[[reference]]`` source other than ``column`` (``behavior_json``), the
            reader of its per-episode annotation files; a source without one is not read (a note says so).
            :func:`~phaselabel.datasets.source.open_source` and
            :func:`~phaselabel.datasets.behavior.open_behavior1k` pass the known readers.

    Raises:
        DatasetError: no ``meta/info.json``, an unsupported ``codebase_version``, no episode list,
            or no mapping can be guessed.
        ConfigError: both ``mapping`` and ``profile`` given, or an unknown profile.
    """
    path = Path(root)
    name = path.resolve().name or str(path)
    if not path.is_dir():
        raise DatasetError(f"{path} is not a folder", dataset=name)
    info = read_info(path, name)
    version = str(info.get("codebase_version") or "")
    if version not in SUPPORTED_VERSIONS:
        raise DatasetError(
            f"codebase_version {version or '(missing)'!r} is not supported; supported: {', '.join(SUPPORTED_VERSIONS)}",
            dataset=name,
            field="codebase_version",
        )
    fps_value = info.get("fps")
    if isinstance(fps_value, bool) or not isinstance(fps_value, (int, float)) or not fps_value > 0:
        raise DatasetError(f"fps must be a positive number, got {fps_value!r}", dataset=name, field="fps")
    if mapping is not None and profile is not None:
        raise ConfigError("give a field mapping or a profile, not both")
    notes: list[str] = []
    if mapping is None:
        if profile is None or profile == "generic":
            try:
                mapping, notes = guess_mapping(info, stats=LazyStats(path))
            except DatasetError as exc:
                raise DatasetError(
                    exc.problem,
                    dataset=name,
                    field=exc.field,
                    fix=mapping_fix(str(path)),
                ) from None
        else:
            mapping = builtin_profile(profile)
    episodes = read_episodes(path, name, version)
    tasks = read_tasks(path, name, version)
    dataset = LeRobotDataset(
        root=path,
        name=name,
        info=info,
        version=version,
        fps=float(fps_value),
        mapping=mapping,
        notes=notes,
        episodes=episodes,
        tasks=tasks,
        config=config,
        reference_readers=reference_readers,
    )
    log.info("opened %s", dataset.describe())
    return dataset
