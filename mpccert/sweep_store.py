r"""The results database and its exports (part of :mod:`mpccert.sweeps`)."""

from __future__ import annotations

import csv
import json
import sqlite3
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .sweep_spec import SweepError

__all__ = ["ResultStore", "write_csv", "write_parquet", "parquet_available"]


# ---------------------------------------------------------------- storage
class ResultStore:
    """The results database: SQLite (WAL) with a table ``points``, one row per point.

    Columns: ``point_id`` (primary key), ``run_id`` (the sweep invocation
    that computed the row), ``finished_at`` (Unix time), ``record`` (the
    whole record as JSON), and one column per record key, added as keys
    appear.  Rows are inserted with ``INSERT OR IGNORE``, so a point is never
    stored twice.

    Parameters
    ----------
    path : path
        The database file (created with its directory).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), timeout=30.0)
        except (OSError, sqlite3.Error) as exc:
            raise SweepError(f"cannot open the results database {str(self.path)!r}: {exc}.") from None
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS points (point_id TEXT PRIMARY KEY, run_id TEXT, finished_at REAL, record TEXT)"
        )
        self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        self._db.commit()
        self._columns = {r[1] for r in self._db.execute("PRAGMA table_info(points)")}

    def close(self) -> None:
        """Close the connection."""
        self._db.close()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def set_meta(self, key: str, value: Any) -> None:
        """Store a JSON value in table ``meta``."""
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value, default=str)))
        self._db.commit()

    def meta(self, key: str) -> Any:
        """A value of table ``meta`` (None if absent)."""
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def done(self) -> set[str]:
        """The point ids already stored."""
        return {r[0] for r in self._db.execute("SELECT point_id FROM points")}

    def write(self, records: Sequence[Mapping[str, Any]], run_id: str) -> int:
        """Insert records (skipping ids already stored); returns how many rows were added."""
        added = 0
        now = time.time()
        with self._db:
            for rec in records:
                for k in rec:
                    if k not in self._columns and k not in ("point_id",):
                        self._db.execute(f'ALTER TABLE points ADD COLUMN "{k.replace(chr(34), "")}"')
                        self._columns.add(k)
                keys = [k for k in rec if k != "point_id"]
                cols = ", ".join(f'"{k}"' for k in keys)
                vals = [_sql_value(rec[k]) for k in keys]
                cur = self._db.execute(
                    f"INSERT OR IGNORE INTO points (point_id, run_id, finished_at, record{', ' + cols if cols else ''}) "
                    f"VALUES (?, ?, ?, ?{', ?' * len(keys)})",
                    [rec["point_id"], run_id, now, json.dumps(rec, default=_json_default), *vals],
                )
                added += cur.rowcount
        return added

    def records(self, ids: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Stored records (with ``run_id``), all or those of ``ids`` in that order."""
        rows = {r[0]: (r[1], r[2]) for r in self._db.execute("SELECT point_id, run_id, record FROM points")}
        order = list(rows) if ids is None else [i for i in ids if i in rows]
        out = []
        for pid in order:
            run_id, text = rows[pid]
            rec = json.loads(text)
            rec["run_id"] = run_id
            out.append(rec)
        return out

    def count(self) -> int:
        """Number of stored rows."""
        return int(self._db.execute("SELECT COUNT(*) FROM points").fetchone()[0])


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def _sql_value(v: Any) -> Any:
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, default=_json_default)
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def write_csv(records: Sequence[Mapping[str, Any]], path: str | Path, first: Sequence[str] = ()) -> Path:
    """Write records as CSV; the columns ``first`` lead, then the others in order of appearance."""
    cols: list[str] = list(first)
    for rec in records:
        for k in rec:
            if k not in cols:
                cols.append(k)
    p = Path(path)
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for rec in records:
            w.writerow(["" if rec.get(c) is None else _sql_value(rec.get(c)) for c in cols])
    return p


def parquet_available() -> bool:
    """Whether :func:`write_parquet` can run (``pyarrow`` is importable)."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def write_parquet(records: Sequence[Mapping[str, Any]], path: str | Path, first: Sequence[str] = ()) -> Path:
    """Write records as Parquet (needs ``pyarrow``; mpccert does not depend on it).

    The columns are those of :func:`write_csv`, in the same order; lists and
    tables are stored as JSON text (as in the database), missing values as
    nulls.  :func:`run_sweep` writes ``results.parquet`` beside
    ``results.csv`` when :func:`parquet_available`.

    Raises
    ------
    ImportError
        Without pyarrow, saying how to install it.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError("Parquet export needs pyarrow: python -m pip install pyarrow") from None
    cols: list[str] = list(first)
    for rec in records:
        for k in rec:
            if k not in cols:
                cols.append(k)
    data = {c: [_sql_value(rec.get(c)) for rec in records] for c in cols}
    arrays = {}
    for c, vals in data.items():
        try:
            arrays[c] = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # a column of mixed kinds (e.g. numbers and text)
            arrays[c] = pa.array([None if v is None else str(v) for v in vals], type=pa.string())
    p = Path(path)
    pq.write_table(pa.table(arrays), p)
    return p
