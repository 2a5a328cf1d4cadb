"""Tables on disk: CSV files written atomically, so an interrupted run never leaves half a file."""

from __future__ import annotations

import contextlib
import csv
import math
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np


def _cell(value) -> str:
    """One CSV cell: floats with full precision, booleans as true/false."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return "nan" if math.isnan(value) else repr(float(value))
    return str(value)


def _umask() -> int:
    """The process's file-creation mask (mkstemp files are private; final files should not be)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[str]:
    """A temporary file's path beside `path`; when the block ends without an error it becomes `path`
    (with the permissions the umask gives new files), otherwise it is removed and `path` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename in (tmp, str(tmp)):
            # The user named path, not our temporary file: say what could not be written.
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise


def write_csv_rows(path: str | Path, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
    """Write a header and rows to path via a temporary file in the same folder, then rename it into place."""
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_cell(v) for v in row])
    return Path(path)


def write_csv_columns(path: str | Path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equal-length arrays as named columns."""
    names = list(columns)
    return write_csv_rows(path, names, zip(*(np.asarray(columns[n]) for n in names)))


def read_csv_rows(path: str | Path) -> list[dict[str, str]]:
    """All rows of a CSV with a header, as dicts of strings."""
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))
