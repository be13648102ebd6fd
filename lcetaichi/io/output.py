"""Atomic output files: write beside the target, then rename, so a reader (or a killed run)
only ever sees the previous complete file or the new complete file.

Every result file of the package is written here: bytes, text, JSON (never NaN: non-finite
numbers become null), compressed npz and the two CSV layouts (a header and rows of numbers,
or named columns with ``#`` comment lines).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np


def _atomic(path: Path, write) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def json_safe(obj):
    """Replace NaN/inf by None (no NaN reaches a result), numpy scalars and arrays by Python
    ones, paths by str."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path, data) -> Path:
    """Indented JSON of `data` after `json_safe`."""
    text = json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"
    _atomic(path, lambda fh: fh.write(text.encode()))
    return Path(path)


def write_npz(path, **arrays) -> None:
    _atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def write_bytes(path, data: bytes) -> None:
    _atomic(path, lambda fh: fh.write(data))


def write_text(path, text: str) -> None:
    _atomic(path, lambda fh: fh.write(text.encode()))


def _rows_csv_text(columns: Sequence[str], rows: np.ndarray) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    integer = [c == "stage" for c in columns]
    for row in rows:
        w.writerow([str(int(v)) if is_int else format(float(v), ".10g")
                    for v, is_int in zip(row, integer)])
    return buf.getvalue()


def write_csv(path, columns: Sequence[str], rows: np.ndarray) -> Path:
    """A header of column names, then one line per row of `rows` (n, len(columns)): numbers
    as %.10g, the ``stage`` column as integers."""
    write_text(path, _rows_csv_text(columns, rows))
    return Path(path)


def _columns_csv_field(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}" if math.isfinite(float(v)) else ""
    return "" if v is None else str(v)


def write_columns_csv(path, columns: Mapping[str, Sequence], comments: Sequence[str] = ()
                      ) -> Path:
    """Equal-length named columns as CSV, after one ``# comment`` line per comment; booleans
    as 1/0, floats as %.10g, non-finite numbers and None as empty fields."""
    names = list(columns)
    n = len(columns[names[0]]) if names else 0
    lines = [f"# {c}" for c in comments] + [",".join(names)]
    for i in range(n):
        lines.append(",".join(_columns_csv_field(columns[c][i]) for c in names))
    write_text(path, "\n".join(lines) + "\n")
    return Path(path)
