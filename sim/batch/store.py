"""The results database of a batch (SQLite, standard library) and its CSV / Parquet exports.

Tables (read them with :mod:`sqlite3` or ``pandas.read_sql``):

``runs``, one row per run
    ``key`` (resume key: hash of the resolved scenario and the package version), ``idx``,
    ``params`` (JSON of the swept values), one column per swept key path (named by it; a list
    value as JSON text), ``replicate``, ``seed``, ``status`` (``pending``, ``running``,
    ``complete``, ``failed``), ``error``, ``attempts``, ``frames``, ``sim_s``, ``wall_s``,
    ``cpu_s`` (CPU time of the worker process during the run, all its threads), ``worker``,
    ``threads`` (its renderer / numba / OpenCV threads), ``started``, ``finished`` (Unix time),
    ``version``, ``run_dir``.
``objects``, one row per run and profiled object
    ``key``, ``object``, ``observations``, ``nodes_scored``, ``rmse_rel``, ``within_2sigma``,
    ``nees``, ``coverage`` (fraction of the upper-hemisphere nodes that are scored).
``meta``
    ``name`` / ``value`` pairs: the sweep's name, file, swept key paths.

A run is ``complete`` only once its run directory is in place; a batch killed at any point
leaves its unfinished runs ``running`` or ``pending``, and they are run again on resume.
"""

from __future__ import annotations

import csv
import json
import sqlite3
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from sim.batch.errors import BatchError
from sim.batch.runone import METRICS, RunOutcome

#: Columns of ``runs`` besides the swept parameters.
RUN_COLUMNS = ("key", "idx", "params", "replicate", "seed", "status", "error", "attempts",
               "frames", "sim_s", "wall_s", "cpu_s", "worker", "threads", "started", "finished",
               "version", "run_dir")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY, idx INTEGER, params TEXT NOT NULL, replicate INTEGER, seed INTEGER,
    status TEXT NOT NULL CHECK (status IN ('pending', 'running', 'complete', 'failed')),
    error TEXT, attempts INTEGER NOT NULL DEFAULT 0, frames INTEGER, sim_s REAL, wall_s REAL,
    cpu_s REAL, worker TEXT, threads INTEGER, started REAL, finished REAL, version TEXT,
    run_dir TEXT);
CREATE TABLE IF NOT EXISTS objects (
    key TEXT NOT NULL REFERENCES runs(key), object TEXT NOT NULL, observations INTEGER,
    nodes_scored INTEGER, rmse_rel REAL, within_2sigma REAL, nees REAL, coverage REAL,
    PRIMARY KEY (key, object));
"""


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _cell(v: Any) -> Any:
    return v if v is None or isinstance(v, int | float | str) else json.dumps(v)


class ResultStore:
    """The SQLite results of one batch folder.

    Parameters
    ----------
    path : path-like
        The database file (created when missing).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.db = sqlite3.connect(self.path, timeout=30.0)
            self.db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise BatchError(f"{self.path}: not a usable results database: {exc}") from None
        self.db.row_factory = sqlite3.Row
        have = {r["name"] for r in self.db.execute("PRAGMA table_info(runs)")}
        with self.db:  # a database of an older version gets the columns added since
            for col in RUN_COLUMNS:
                if col not in have:
                    self.db.execute(f"ALTER TABLE runs ADD COLUMN {_q(col)}")

    def close(self) -> None:
        """Close the database."""
        self.db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- writing
    def set_meta(self, **values: Any) -> None:
        """Store ``name = value`` pairs (JSON)."""
        with self.db:
            self.db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                                [(k, json.dumps(v)) for k, v in values.items()])

    def meta(self) -> dict[str, Any]:
        """The stored ``meta`` pairs."""
        return {r["name"]: json.loads(r["value"]) for r in self.db.execute("SELECT * FROM meta")}

    def param_columns(self) -> list[str]:
        """The swept key paths that have a column in ``runs``."""
        cols = [r["name"] for r in self.db.execute("PRAGMA table_info(runs)")]
        return [c for c in cols if c not in RUN_COLUMNS]

    def add_runs(self, runs: Iterable[Any], params: Sequence[str], version: str) -> None:
        """Register runs (``RunSpec``) as pending unless already known; add parameter columns."""
        with self.db:
            have = set(self.param_columns())
            for p in params:
                if p not in have:
                    self.db.execute(f"ALTER TABLE runs ADD COLUMN {_q(p)}")
            for r in runs:
                cols = ["key", "idx", "params", "replicate", "seed", "status", "version",
                        *r.params]
                vals = [r.key, r.index, json.dumps(r.params), r.replicate, r.seed, "pending",
                        version, *(_cell(v) for v in r.params.values())]
                self.db.execute(
                    f"INSERT INTO runs ({', '.join(map(_q, cols))}) VALUES "
                    f"({', '.join('?' * len(cols))}) ON CONFLICT(key) DO UPDATE SET "
                    "idx = excluded.idx", vals)

    def status(self, key: str) -> str | None:
        """A run's status, or None when unknown."""
        row = self.db.execute("SELECT status FROM runs WHERE key = ?", (key,)).fetchone()
        return None if row is None else row["status"]

    def mark_running(self, key: str) -> None:
        """A run was handed to a worker."""
        with self.db:
            self.db.execute("UPDATE runs SET status = 'running', attempts = attempts + 1, "
                            "started = ?, finished = NULL, error = NULL WHERE key = ?",
                            (time.time(), key))

    def mark_pending(self, key: str) -> None:
        """A run goes back to the queue (its worker was lost before it finished)."""
        with self.db:
            self.db.execute("UPDATE runs SET status = 'pending' WHERE key = ?", (key,))

    def record(self, outcome: RunOutcome, run_dir: str | None) -> None:
        """Store a finished run (complete or failed) and its per-object metrics, atomically."""
        with self.db:
            self.db.execute(
                "UPDATE runs SET status = ?, error = ?, frames = ?, sim_s = ?, wall_s = ?, "
                "cpu_s = ?, worker = ?, threads = ?, finished = ?, run_dir = ? WHERE key = ?",
                (outcome.status, outcome.error, outcome.frames, outcome.sim_s, outcome.wall_s,
                 outcome.cpu_s, outcome.worker, outcome.threads, time.time(), run_dir, outcome.key))
            self.db.execute("DELETE FROM objects WHERE key = ?", (outcome.key,))
            self.db.executemany(
                f"INSERT INTO objects (key, object, {', '.join(METRICS)}) VALUES "
                f"(?, ?, {', '.join('?' * len(METRICS))})",
                [(outcome.key, name, *(m.get(k) for k in METRICS))
                 for name, m in outcome.objects.items()])

    # ---------------------------------------------------------------- reading
    def runs(self, keys: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """Rows of ``runs`` (all, or these keys in this order) as dicts, ``params`` decoded."""
        rows = {r["key"]: dict(r) for r in self.db.execute("SELECT * FROM runs ORDER BY idx")}
        order = list(rows) if keys is None else [k for k in keys if k in rows]
        out = []
        for k in order:
            r = rows[k]
            r["params"] = json.loads(r["params"])
            out.append(r)
        return out

    def objects(self) -> list[dict[str, Any]]:
        """Rows of ``objects`` as dicts."""
        return [dict(r) for r in self.db.execute("SELECT * FROM objects ORDER BY key, object")]

    def counts(self, keys: Iterable[str] | None = None) -> dict[str, int]:
        """Runs per status (over these keys, or all)."""
        out = {"pending": 0, "running": 0, "complete": 0, "failed": 0}
        for r in self.runs(keys):
            out[r["status"]] += 1
        return out

    def wide(self, keys: Iterable[str] | None = None) -> tuple[list[str], list[list[Any]]]:
        """One row per run: run columns, swept parameters, then ``OBJECT.metric`` columns."""
        runs = self.runs(keys)
        params = self.param_columns()
        objs: dict[str, dict[str, dict[str, Any]]] = {}
        for o in self.objects():
            objs.setdefault(o["key"], {})[o["object"]] = o
        names = sorted({n for per in objs.values() for n in per})
        base = [c for c in RUN_COLUMNS if c != "params"]
        header = [*base, *params, *(f"{n}.{m}" for n in names for m in METRICS)]
        rows = []
        for r in runs:
            per = objs.get(r["key"], {})
            rows.append([*(r[c] for c in base), *(r.get(p) for p in params),
                         *(per.get(n, {}).get(m) for n in names for m in METRICS)])
        return header, rows

    def export_csv(self, path: str | Path, keys: Iterable[str] | None = None) -> Path:
        """Write the wide table as CSV."""
        header, rows = self.wide(keys)
        path = Path(path)
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
        return path

    def export_parquet(self, path: str | Path, keys: Iterable[str] | None = None) -> Path | None:
        """Write the wide table as Parquet if pyarrow is installed (else None)."""
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return None
        header, rows = self.wide(keys)
        columns = {h: [row[i] for row in rows] for i, h in enumerate(header)}
        pq.write_table(pa.table(columns), Path(path))
        return Path(path)
