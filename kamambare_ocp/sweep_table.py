"""The tidy table of a sweep: one row per point, written as ``sweep.csv`` (and Parquet).

Columns (SI units, the unit in the name): ``point`` (directory name), ``index``, ``key`` (hash
of the resolved problem), the varied fields by dotted name, ``status`` (Ipopt's status in words,
``bad_input``, ``error`` or ``worker_lost``), ``success``, ``accepted`` (the re-simulation
passed the tolerance, as for a single solve; empty without verification), ``acceptance`` (why
not) and ``verified_by`` (``open loop``, or ``closed loop (open-loop unstable)`` with
``closed_loop_tracking_error_rad`` and ``closed_loop_landing_error_m``), ``source`` (``solved``
in this run or ``resumed`` from an earlier one), ``error``, ``warm_start_from``, ``iterations``,
``construction_time_s``, ``solve_time_s``, ``wall_time_s``, ``objective_J``, ``energy_<term>_J``
for every energy term, ``peak_current_A`` / ``peak_voltage_V`` (largest |i|, |V| over every
motor and point) with the motor that reaches it and the limits ``current_limit_A`` /
``voltage_limit_V``, ``max_constraint_violation``, ``collocation_error_estimate``; with mesh
refinement ``mesh_intervals``, ``mesh_rounds``, ``mesh_converged``, ``mesh_error_estimate``,
``mesh_tolerance``, ``iterations_all_rounds`` and ``solve_time_all_rounds_s`` (``iterations``
and ``solve_time_s`` are the kept round's); ``verify_<measure>`` (the re-simulation drifts, rad
or m), ``baseline_J`` and, with multi-start, ``multistart_runs`` and ``multistart_spread_J``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Leading columns, in order (the varied fields follow ``key``).
LEAD = ("point", "index", "key")
STATUS = ("status", "success", "accepted", "verified_by", "source", "error", "warm_start_from")


def _peaks(motors: dict[str, Any]) -> dict[str, Any]:
    if not motors:
        return {}
    im = max(motors, key=lambda m: motors[m]["max_abs_current"])
    vm = max(motors, key=lambda m: motors[m]["max_abs_voltage"])
    return {
        "peak_current_A": motors[im]["max_abs_current"],
        "peak_current_motor": im,
        "current_limit_A": motors[im]["current_limit"],
        "peak_voltage_V": motors[vm]["max_abs_voltage"],
        "peak_voltage_motor": vm,
        "voltage_limit_V": motors[vm]["voltage_limit"],
    }


def _mesh_columns(refinement: dict[str, Any] | None) -> dict[str, Any]:
    """The mesh refinement's columns (none when it was off): the final mesh's intervals, the
    rounds, whether the estimate reached the tolerance, the estimate and the tolerance, and the
    Ipopt iterations and solve seconds of every round (``iterations`` and ``solve_time_s`` are
    the kept round's)."""
    if not refinement:
        return {}
    rounds = refinement.get("rounds") or []
    final = refinement.get("final_mesh") or []
    return {
        "mesh_intervals": len(final) - 1 if final else None,
        "mesh_rounds": len(rounds),
        "mesh_converged": refinement.get("converged"),
        "mesh_error_estimate": refinement.get("error"),
        "mesh_tolerance": refinement.get("tolerance"),
        "iterations_all_rounds": refinement.get("iterations"),
        "solve_time_all_rounds_s": refinement.get("solve_time_s"),
    }


def summary_row(summary: dict[str, Any]) -> dict[str, Any]:
    """The measured columns of a point from its ``summary.json``."""
    row: dict[str, Any] = {
        "status": summary.get("status"),
        "success": bool(summary.get("success")),
        "iterations": summary.get("iterations"),
        "construction_time_s": summary.get("construction_time_s"),
        "solve_time_s": summary.get("solve_time_s"),
        "objective_J": summary.get("objective"),
    }
    for term, val in (summary.get("energies_J") or {}).items():
        row[f"energy_{term}_J"] = val
    row.update(_peaks(summary.get("motors") or {}))
    row["max_constraint_violation"] = summary.get("max_constraint_violation")
    row["collocation_error_estimate"] = summary.get("collocation_error_estimate")
    row.update(_mesh_columns(summary.get("mesh_refinement")))
    acc = summary.get("acceptance")
    if acc:
        row["accepted"] = acc.get("accepted")
        row["acceptance"] = "; ".join(acc.get("reasons") or []) or None
        row["verified_by"] = acc.get("verified_by")
    cl = (summary.get("verification") or {}).get("closed_loop")
    if cl:  # an open-loop unstable point checked in closed loop
        row["closed_loop_tracking_error_rad"] = cl.get("max_tracking_error_rad")
        row["closed_loop_landing_error_m"] = cl.get("landing_error_m")
    for k, v in (summary.get("verification") or {}).items():
        if isinstance(v, (int, float)) and not isinstance(v, bool) or v is None:
            row[f"verify_{k}"] = v
    base = summary.get("baseline") or {}
    if base.get("objective") is not None:
        row["baseline_J"] = base["objective"]
    ms = summary.get("multistart")
    if ms:
        row["multistart_runs"] = ms.get("runs")
        row["multistart_spread_J"] = ms.get("spread_J")
    return row


@dataclass
class SweepTable:
    """Rows of a sweep (dictionaries, one per point, in point order) and their columns."""

    rows: list[dict[str, Any]]
    fields: tuple[str, ...] = ()

    @property
    def columns(self) -> list[str]:
        """Every column: the leading ones, the varied fields, the status, then the rest."""
        first = [*LEAD, *self.fields, *STATUS]
        rest: list[str] = []
        for r in self.rows:
            rest.extend(k for k in r if k not in first and k not in rest)
        return first + rest

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """A column as a float array (NaN where empty or not a number)."""
        out = []
        for r in self.rows:
            v = r.get(name)
            try:
                out.append(float(v) if v is not None and v != "" else math.nan)
            except (TypeError, ValueError):
                out.append(math.nan)
        return np.array(out)

    def values(self, name: str) -> list[Any]:
        """A column as Python values (``None`` where empty)."""
        return [r.get(name) for r in self.rows]

    # ---------------------------------------------------------------------------- files
    def write_csv(self, path: str | Path) -> Path:
        """Write the table as CSV atomically (lists as JSON, empty cells for ``None``)."""
        cols = self.columns
        p = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}-", dir=p.parent)
        with os.fdopen(fd, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for r in self.rows:
                w.writerow([_cell(r.get(c)) for c in cols])
        os.chmod(tmp, 0o644)
        os.replace(tmp, p)
        return p

    def write_parquet(self, path: str | Path) -> Path | None:
        """Write the table as Parquet if pyarrow is installed (``None`` if it is not)."""
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return None
        cols = self.columns
        data = {c: [_arrow_cell(r.get(c)) for r in self.rows] for c in cols}
        arrays = {}
        for c, vals in data.items():
            kinds = {type(v) for v in vals if v is not None}
            if kinds <= {int, float} and kinds & {float}:
                vals = [None if v is None else float(v) for v in vals]
            elif len(kinds) > 1:
                vals = [None if v is None else str(v) for v in vals]
            arrays[c] = pa.array(vals)
        p = Path(path)
        tmp = p.with_name(f".{p.name}.tmp")
        pq.write_table(pa.table(arrays), tmp)
        os.replace(tmp, p)
        return p

    def to_pandas(self) -> Any:
        """The table as a :class:`pandas.DataFrame` (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=self.columns)

    @classmethod
    def read_csv(cls, path: str | Path) -> SweepTable:
        """Read a ``sweep.csv`` back (numbers, booleans and JSON lists parsed)."""
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = [{k: _parse(v) for k, v in r.items()} for r in reader]
            header = reader.fieldnames or []
        known = set(LEAD) | set(STATUS)
        try:
            end = header.index("status")
        except ValueError:
            end = len(header)
        fields = tuple(h for h in header[len(LEAD) : end] if h not in known)
        return cls(rows, fields)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def _arrow_cell(v: Any) -> Any:
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _parse(s: str | None) -> Any:
    if s is None or s == "":
        return None
    if s in ("true", "false"):
        return s == "true"
    if s[0] in "[{":
        try:
            return json.loads(s)
        except ValueError:
            return s
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def sort_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows in point order."""
    return sorted(rows, key=lambda r: int(r["index"]))


__all__ = ["SweepTable", "sort_rows", "summary_row"]
