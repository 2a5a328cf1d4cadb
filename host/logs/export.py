"""A parsed log as a table on disk: CSV (host.tables, written atomically) or parquet (pyarrow), raw and SI columns.

One stream gives its own columns (Stream.columns). All streams give one table of every record in time
order: `stream`, `t_s`, then `<stream>.<column>` for each stream's columns, empty where a row is
another stream's. Nothing is rounded: raw values stay integers, floats keep every digit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hil_sim.errors import InputError
from host.logs.parse import Log
from host.tables import atomic_output, write_csv_columns

FORMATS = (".csv", ".parquet")


def table(log: Log, stream: str | None = None) -> dict[str, np.ndarray]:
    """Columns of one stream, or of every stream merged in time order (masked where a row has no value)."""
    if stream is not None:
        if stream not in log.streams:
            raise InputError(f"the log has no stream '{stream}' (it has: {', '.join(log.streams)})")
        return log.streams[stream].columns()
    streams = list(log.streams.values())
    t = np.concatenate([s.si.get(s.schema.clock.si_name, np.full(len(s), np.nan)) for s in streams])
    which = np.concatenate([np.full(len(s), i) for i, s in enumerate(streams)]).astype(np.int64)
    index = np.concatenate([np.arange(len(s)) for s in streams]).astype(np.int64)
    order = np.lexsort((index, which, t))
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    n = order.size
    cols: dict[str, np.ndarray] = {"stream": np.array([streams[i].name for i in which[order]], dtype=object), "t_s": t[order]}
    start = 0
    for s in streams:
        rows = rank[start : start + len(s)]
        start += len(s)
        for name, values in s.columns().items():
            full = np.ma.masked_all(n, dtype=values.dtype)
            full[rows] = values
            cols[f"{s.name}.{name}"] = full
    return cols


def _write_parquet(path: Path, cols: dict[str, np.ndarray], metadata: dict[str, str]) -> Path:
    """Parquet via a temporary file in the same folder, renamed into place."""
    import pyarrow as pa  # pyarrow: loaded by a parquet export only, not by every command
    import pyarrow.parquet as pq  # pyarrow: as above

    arrays = {}
    for name, values in cols.items():
        mask = np.ma.getmaskarray(values) if np.ma.isMaskedArray(values) else None
        data = np.ma.getdata(values)
        if data.dtype == object:
            arrays[name] = pa.array(data.tolist(), type=pa.string(), mask=mask)
        else:
            arrays[name] = pa.array(data, mask=mask)
    tab = pa.table(arrays).replace_schema_metadata(metadata)
    with atomic_output(path) as tmp:
        pq.write_table(tab, tmp)
    return path


def _csv_column(values: np.ndarray) -> np.ndarray:
    """Masked entries become empty cells."""
    if not np.ma.isMaskedArray(values):
        return values
    out = np.ma.getdata(values).astype(object)
    out[np.ma.getmaskarray(values)] = ""
    return out


def export(log: Log, path: str | Path, stream: str | None = None) -> Path:
    """Writes the log (or one stream) to path; the format follows the suffix (.csv or .parquet)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(f"--out must end in .csv or .parquet, got '{path.name}'")
    cols = table(log, stream)
    if suffix == ".csv":
        return write_csv_columns(path, {name: _csv_column(v) for name, v in cols.items()})
    metadata = {
        "landfish.header": log.header.text,
        "landfish.report": json.dumps(log.report.as_dict()),
        "landfish.stream": stream or "all",
    }
    return _write_parquet(path, cols, metadata)
