"""The journal (one JSON row per line) and the writers of tables and figures.

Every file is written whole: a temporary file in the same folder, then a rename
(:func:`smcone.outputs.atomic_path`), with the mode the umask gives.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from ..errors import MissingDependency

__all__ = ["read_journal", "append_row", "cell", "csv_text", "write_text", "write_csv",
           "write_parquet", "write_figure", "finite", "FIGURE_DPI"]

#: Resolution of the figures written by :func:`write_figure`, dots per inch.
FIGURE_DPI = 150


# -- journal -------------------------------------------------------------------------------
def read_journal(path: str | Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Rows of a journal, in file order; a truncated or garbled line is dropped.

    Parameters
    ----------
    path : str or path
        ``rows.jsonl`` (missing: no rows).
    repair : bool
        Rewrite the file without the bad lines (so that appending stays valid).

    Returns
    -------
    list of dict
        Rows that have a ``key`` field.
    """
    path = Path(path)
    if not path.exists():
        return []
    rows, bad = [], 0
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.endswith("\n"):
                bad += 1  # cut mid-write
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                bad += 1
                continue
            if isinstance(row, dict) and "key" in row:
                rows.append(row)
            else:
                bad += 1
    if bad and repair:
        write_text(path, "".join(json.dumps(r) + "\n" for r in rows))
    return rows


def append_row(fh: TextIO, row: Mapping[str, Any]) -> None:
    """Append one row to an open journal and flush it (a crash loses at most this row)."""
    fh.write(json.dumps(row) + "\n")
    fh.flush()


# -- tables --------------------------------------------------------------------------------
def cell(v: Any) -> str:
    """One CSV cell: empty for None, ``repr`` for floats (round-trips), JSON for lists."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return repr(float(v))
    if isinstance(v, int):
        return str(int(v))
    if isinstance(v, list | dict):
        return json.dumps(v)
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        return str(v)
    if isinstance(v, np.floating):
        return repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text of ``rows`` (missing fields empty), header first, ``\\n`` line ends."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in columns])
    return buf.getvalue()


def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text whole (:func:`smcone.outputs.write_text`)."""
    from ..outputs import write_text as write

    return write(Path(path), text)


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]],
              columns: Sequence[str]) -> Path:
    """Write :func:`csv_text` of ``rows`` whole."""
    return write_text(path, csv_text(rows, columns))


def _arrow_table(rows: Sequence[Mapping[str, Any]], cols: Sequence[str],
                 strings: Sequence[str]):
    import pyarrow as pa

    arrays = []
    for c in cols:
        vals = [r.get(c) for r in rows]
        try:
            arr = pa.array(vals, type=pa.string() if c in strings else None)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, OverflowError):
            arr = pa.array([None if v is None else cell(v) for v in vals], type=pa.string())
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, names=list(cols))


def write_parquet(path: str | Path, rows: Sequence[Mapping[str, Any]],
                  columns: Sequence[str], *, strings: Sequence[str] = ()) -> Path:
    """Write ``rows`` as Parquet whole (columns of mixed type become strings).

    Parameters
    ----------
    path : str or path
    rows : sequence of dict
    columns : sequence of str
    strings : sequence of str
        Columns always stored as strings.

    Raises
    ------
    MissingDependency
        pyarrow is not installed.
    """
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise MissingDependency("Parquet needs the optional package 'pyarrow': "
                                "pip install 'smcone[study]'") from None
    from ..outputs import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        pq.write_table(_arrow_table(rows, columns, strings), str(tmp))
    return path


def write_figure(fig, path: str | Path, *, dpi: int = FIGURE_DPI) -> Path:
    """Save a matplotlib figure as PNG whole."""
    from ..outputs import atomic_path

    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


def finite(v: Any) -> float | None:
    """``float(v)`` if it is a finite number (bools excluded), else None."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    v = float(v)
    return v if math.isfinite(v) else None
