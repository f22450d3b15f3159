"""Sweep results on disk, written point by point and resumable.

An output directory holds

- ``sweep.json``: what was swept (study, paths, every point's values), to check that a
  resumed sweep is the same sweep;
- ``results.csv``: the tidy table, one row per point × controller × metric, columns
  ``point``, one per swept path (values as written in the study, file units),
  ``controller``, ``metric``, ``value`` (SI), ``status`` (``ok`` | ``failed``) and
  ``reason``; a failed run has one row with an empty metric;
- ``points.jsonl``: one line per finished point, ``{"point", "params", "status",
  "reason", "runs"}`` (the runs as in ``reatool run --json``).

Rows of a point are appended (and flushed) when it finishes, its ``points.jsonl`` line
after them: a point is complete when that line is.  On resume the table is rebuilt from
the complete lines, so an interrupted sweep loses only the points that were running and
never holds a point twice.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from reatool.errors import InputError
from reatool.jsonsafe import json_safe

__all__ = ["SweepStore", "FIXED_COLUMNS", "rows_of", "read_points"]

FIXED_COLUMNS = ("controller", "metric", "value", "status", "reason")


def rows_of(record: dict) -> list[dict]:
    """The tidy rows of a point record (see the module docstring)."""
    return list(record.get("rows", []))


def read_points(path: Path) -> dict[int, dict]:
    """Complete point records of a ``points.jsonl`` (a cut-off last line is ignored)."""
    out: dict[int, dict] = {}
    if not path.is_file():
        return out
    text = path.read_text(encoding="utf-8")
    for line in text.split("\n")[:-1] if not text.endswith("\n") else text.split("\n"):
        line = line.strip()
        if not line:
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        pid = rec.get("point")
        if isinstance(pid, int) and pid not in out:
            out[pid] = rec
    return out


class SweepStore:
    """The files of one sweep (see the module docstring), or memory only.

    The same mechanism stores other sets of points run per controller (the evaluation
    of controllers over record suites, :mod:`reatool.evaluation`): ``files``, the name
    of the quantity column and the ``point`` column are parameters.

    Parameters
    ----------
    out : str or Path or None
        Output directory (None: keep the records in memory only).
    signature : dict
        ``{"study", "paths", "points"}``: what is swept.
    resume : bool
        Keep the complete points of a previous run of the same sweep (else start anew).
    files : (str, str, str)
        Names of the signature, table and record files (default ``sweep.json``,
        ``results.csv``, ``points.jsonl``).
    quantity : str
        Name of the table's quantity column and of the rows' key for it (``metric``).
    point_column : bool
        Whether the table starts with the point's id.
    what : str
        What the points are, in messages (``sweep``).

    Raises
    ------
    InputError
        ``resume`` on a directory that holds a different sweep.
    """

    def __init__(self, out: str | Path | None, signature: dict, resume: bool = False, *,
                 files: tuple[str, str, str] = ("sweep.json", "results.csv", "points.jsonl"),
                 quantity: str = "metric", point_column: bool = True, what: str = "sweep"):
        self.signature = json_safe(signature)
        self.paths: list[str] = list(signature["paths"])
        self.files, self.quantity, self.point_column = tuple(files), quantity, point_column
        self.columns = ((["point"] if point_column else []) + [*self.paths, "controller",
                        quantity, *FIXED_COLUMNS[2:]])
        self.records: dict[int, dict] = {}
        self.out = None if out is None else Path(out)
        if self.out is None:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        sig_name, table_name, records_name = self.files
        sig_file = self.out / sig_name
        if resume and sig_file.is_file():
            old = json.loads(sig_file.read_text(encoding="utf-8"))
            if (old.get("paths") != self.signature["paths"]
                    or old.get("points") != self.signature["points"]):
                raise InputError(f"holds the results of a different {what} (other paths or "
                                 "values); use another --out or drop --resume",
                                 str(self.out))
            if old.get("inputs") != self.signature.get("inputs"):
                raise InputError(f"holds the results of this {what} for a different study or "
                                 "model (the files changed since); use another --out or "
                                 "drop --resume", str(self.out))
            self.records = read_points(self.out / records_name)
        sig_file.write_text(json.dumps(self.signature, indent=1) + "\n", encoding="utf-8")
        # rebuild both files from the complete records (drops cut-off or orphan rows)
        with open(self.out / table_name, "w", newline="", encoding="utf-8") as fh:
            fh.write(self._csv_text([self._header()] + [
                r for pid in sorted(self.records) for r in self._csv_rows(self.records[pid])]))
        with open(self.out / records_name, "w", encoding="utf-8") as fh:
            for pid in sorted(self.records):
                fh.write(json.dumps(self.records[pid]) + "\n")

    def _header(self) -> list[str]:
        return list(self.columns)

    def _csv_rows(self, record: dict) -> list[list]:
        out = []
        for r in rows_of(record):
            v = r.get("value")
            out.append(([record["point"]] if self.point_column else [])
                       + [*[record["params"][p] for p in self.paths],
                          r["controller"], r.get(self.quantity, ""),
                          "" if v is None else repr(float(v)), r["status"], r.get("reason", "")])
        return out

    @staticmethod
    def _csv_text(rows: list[list]) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(rows)
        return buf.getvalue()

    @property
    def done(self) -> set[int]:
        """Ids of the complete points."""
        return set(self.records)

    def write(self, record: dict) -> bool:
        """Append a finished point (ignored if that point is already stored).

        Returns
        -------
        bool
            True if it was new.
        """
        pid = record["point"]
        if pid in self.records:
            return False
        record = json_safe(record)
        self.records[pid] = record
        if self.out is not None:
            with open(self.out / self.files[1], "a", newline="", encoding="utf-8") as fh:
                fh.write(self._csv_text(self._csv_rows(record)))
                fh.flush()
            with open(self.out / self.files[2], "a", encoding="utf-8") as fh:
                fh.write(json.dumps(record) + "\n")
                fh.flush()
        return True

    def dataframe(self):
        """The tidy table as a pandas DataFrame (columns as in ``results.csv``)."""
        import pandas as pd

        rows = []
        for pid in sorted(self.records):
            rec = self.records[pid]
            for r in rows_of(rec):
                rows.append({"point": pid, **{p: rec["params"][p] for p in self.paths},
                             "controller": r["controller"],
                             self.quantity: r.get(self.quantity, ""),
                             "value": math.nan if r.get("value") is None else float(r["value"]),
                             "status": r["status"], "reason": r.get("reason", "")})
        return pd.DataFrame(rows, columns=self.columns)

    def points_json(self) -> dict:
        """``{"points": [{"params", "status", "reason", "runs"}]}`` in point order."""
        return {"points": [{"point": pid, "params": self.records[pid]["params"],
                            "status": self.records[pid]["status"],
                            "reason": self.records[pid].get("reason", ""),
                            "runs": self.records[pid].get("runs", [])}
                           for pid in sorted(self.records)]}
