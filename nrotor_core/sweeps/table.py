"""The result of a sweep: one row per flight, its parameters and its metrics.

Columns, in order: ``flight`` (the flight's position in the grid or sample, from 0), one
column per vary key (named by it: ``vehicle.mass``, ``fail_rotor``...), the chosen
metrics (:data:`nrotor_core.sweeps.metrics.METRICS`), then ``crash`` (why the flight
crashed, "" if it did not) and ``error`` (why its combination of values was refused, ""
if it flew). Rows are in flight order; an interrupted or cancelled sweep has the rows of
the flights that finished (``complete`` False).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field

import numpy as np

from .plan import SweepError

__all__ = ["SweepTable"]


def _cell(v):
    """One CSV field (:meth:`SweepTable.to_csv`)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return repr(v) if isinstance(v, float) else v


@dataclass(frozen=True, eq=False)
class SweepTable:
    """Rows of a sweep (module notes).

    Attributes
    ----------
    columns : dict
        Column name -> list of values, one per row.
    parameters : tuple of str
        The vary keys (their columns follow ``flight``).
    metrics : tuple of str
        The metric columns.
    test : str
    planned : int
        Flights in the sweep (``len(table)`` of them finished).
    complete : bool
        Every planned flight is in the table.
    info : dict
        How it ran: ``runner`` ("threads" or "dask"), ``workers``, ``seconds``,
        ``flights_per_second``, ``chunks``, ``processes`` (ids of the processes that flew),
        ``kernel_loads`` (chunks that were the first of their process: where the Numba
        kernels were compiled or loaded from the cache).
    """

    columns: dict
    parameters: tuple
    metrics: tuple
    test: str
    planned: int
    complete: bool
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["flight"])

    def __getitem__(self, name: str) -> np.ndarray:
        """One column as an array (``object`` dtype for text and parameters that mix types)."""
        values = self.columns[name]
        if name in ("crash", "error") or any(v is None or isinstance(v, str) for v in values):
            return np.array(values, dtype=object)
        return np.array(values)

    @property
    def names(self) -> tuple:
        return tuple(self.columns)

    def row(self, i: int) -> dict:
        return {name: values[i] for name, values in self.columns.items()}

    def rows(self) -> list:
        return [self.row(i) for i in range(len(self))]

    def to_csv(self, path) -> None:
        """Write the table as CSV: a header of column names, then one line per flight;
        numbers as Python writes them (round-trip exact), booleans ``True``/``False``, and
        ``None`` and a metric that has no value (NaN in the table: the overshoot of a crashed
        flight) as an empty field: no non-finite number reaches a file."""
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(self.names)
            for i in range(len(self)):
                w.writerow([_cell(self.columns[n][i]) for n in self.names])

    def to_arrow(self):
        """The table as a ``pyarrow.Table`` (the sweep's description in its schema metadata)."""
        try:
            import pyarrow as pa
        except ImportError:
            raise SweepError("writing Parquet needs pyarrow: python3 -m pip install pyarrow "
                             "(or pip install 'nrotor-lab[sweep]'), or write .csv") from None  # fmt: skip
        arrays = {}
        for name, values in self.columns.items():
            kinds = {type(v) for v in values if v is not None}
            if kinds and kinds <= {int, float} and float in kinds:  # ints and floats: one float column, no value null
                values = [None if v is None or not math.isfinite(v) else float(v) for v in values]
                arrays[name] = pa.array(values, type=pa.float64())  # (float even where no flight has a value)
            else:
                arrays[name] = pa.array([None if v is None else str(v) for v in values] if len(kinds) > 1 else values)
        meta = {"test": self.test, "parameters": list(self.parameters), "metrics": list(self.metrics),
                "planned": self.planned, "complete": self.complete}  # fmt: skip
        return pa.table(arrays).replace_schema_metadata({"nrotor_sweep": json.dumps(meta)})

    def to_parquet(self, path) -> None:
        """Write the table as Parquet (needs pyarrow); types kept (booleans, floats, integers,
        text; None and a metric with no value, NaN in the table, as null)."""
        table = self.to_arrow()  # says what to install without pyarrow
        import pyarrow.parquet as pq

        pq.write_table(table, path)

    def write(self, path) -> None:
        """:meth:`to_parquet` for ``*.parquet``, else :meth:`to_csv`."""
        if str(path).lower().endswith((".parquet", ".pq")):
            self.to_parquet(path)
        else:
            self.to_csv(path)

    def summary(self) -> dict:
        """Plain data for a report: flights, how many were stable, each metric's min/median/max
        over the rows where it is finite."""
        out = {"flights": len(self), "planned": self.planned, "complete": self.complete, "test": self.test,
               "stable": int(sum(bool(v) for v in self.columns.get("stable", []))),
               "refused": int(sum(1 for e in self.columns["error"] if e))}  # fmt: skip
        for m in self.metrics:
            if m == "stable":
                continue
            finite = [float(v) for v in self.columns[m] if isinstance(v, float) and math.isfinite(v)]
            out[m] = ({"min": min(finite), "median": float(np.median(finite)), "max": max(finite)}
                      if finite else None)  # fmt: skip
        return out
