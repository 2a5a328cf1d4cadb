"""JSON for the host: one conversion to JSON values (numpy-safe, NaN to null), one atomic writer, one reader."""

from __future__ import annotations

import json
import math
from pathlib import Path

from host.tables import atomic_output


def json_ready(value):
    """A JSON-ready copy: numpy arrays and scalars to Python, paths to strings, NaN and infinities to null.

    Anything else JSON cannot hold (an object) stays as it is, so json.dumps refuses it with a TypeError.
    """
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k if isinstance(k, (str, int, float, bool)) or k is None else str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def json_text(payload) -> str:
    """payload as indented JSON text (json_ready first); TypeError for a value JSON cannot hold."""
    return json.dumps(json_ready(payload), indent=2, allow_nan=False)


def write_json(path: str | Path, payload) -> Path:
    """Write payload as JSON via a temporary file renamed into place: the old file survives any failure (the text is
    complete before the file is touched)."""
    text = json_text(payload)
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        handle.write(text + "\n")
    return Path(path)


def read_json(path: str | Path) -> dict | None:
    """A JSON object from path; None when it is missing or not a readable object."""
    try:
        with open(path) as handle:
            value = json.load(handle)
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None
