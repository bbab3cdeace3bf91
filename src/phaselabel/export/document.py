"""One reader for every schema-versioned JSON artifact (``phases.json``, ``reasoning.json``, ``streams.json``).

Each artifact has one pydantic model; :func:`read_document` reads a file into it and turns every way a
file can be wrong — unreadable, not JSON, not an object, an unknown schema version, a missing or
mistyped field — into a :class:`~phaselabel.errors.PhaselabelError` that names the file and the field.
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from phaselabel.errors import PhaselabelError

__all__ = ["parse_document", "read_document", "validation_problems"]

M = TypeVar("M", bound=BaseModel)

#: At most this many field problems are listed in one error message.
_MAX_PROBLEMS = 6


def validation_problems(exc: ValidationError) -> str:
    """The first few problems of a validation error as ``field.path: message; …``."""
    return "; ".join(
        f"{'.'.join(map(str, e['loc'])) or '(document)'}: {e['msg']}" for e in exc.errors()[:_MAX_PROBLEMS]
    )


def read_document(
    path: str | os.PathLike[str], model: type[M], *, what: str, versions: Mapping[str, int | Collection[int]]
) -> M:
    """Read and validate one JSON artifact.

    Args:
        path: the file.
        model: the artifact's pydantic model.
        what: the artifact's name in messages (``streams.json``).
        versions: version keys the file must carry with exactly these values (e.g. ``{"schema_version": 1}``), or
            one of a collection of values (``{"schema_version": (1, 2)}``: a reader that still reads version 1).

    Returns:
        The validated document.

    Raises:
        PhaselabelError: the file cannot be read, is not a JSON object, carries another version, or breaks
            the model; the message names the file (and the fields).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PhaselabelError(f"{p}: cannot read {what}: {exc}") from exc
    return parse_document(text, model, where=str(p), what=what, versions=versions)


def parse_document(
    text: str, model: type[M], *, where: str, what: str, versions: Mapping[str, int | Collection[int]]
) -> M:
    """Parse and validate one JSON artifact's text (read from a file, an fsspec store, …).

    Args:
        text: the JSON text.
        model: the artifact's pydantic model.
        where: the file or URL, for messages.
        what: the artifact's name in messages (``streams.json``).
        versions: version keys the document must carry with exactly these values (or one of a collection).

    Returns:
        The validated document.

    Raises:
        PhaselabelError: see :func:`read_document`.
    """
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PhaselabelError(f"{where}: cannot read {what}: {exc}") from exc
    if not isinstance(raw, dict):
        raise PhaselabelError(f"{where}: {what} must hold a JSON object, got {type(raw).__name__}")
    for key, expected in versions.items():
        found = raw.get(key)
        allowed = (expected,) if isinstance(expected, int) else tuple(expected)
        if isinstance(found, bool) or found not in allowed:
            reads = " and ".join(str(v) for v in allowed)
            raise PhaselabelError(f"{where}: {key} {found!r} is not supported (this phaselabel reads {reads})")
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise PhaselabelError(f"{where}: invalid {what}: {validation_problems(exc)}") from None
