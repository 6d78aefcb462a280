"""A sweep's runs kept on disk as they finish, never in memory: each group's rows appended to
the sweep's CSV table, its metrics and completion (float64, full precision) to a scratch file
that has no name — made in the table's folder and unlinked at once, so that no kill leaves it
behind and its space returns when the file is closed — and read back ``CHUNK`` runs at a time
for the summary and the figures (:mod:`coopctl.studies.run_statistics`).
"""
from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import existing_ancestor
from coopctl.studies.sweep import METRICS, GroupResult, SweepPlan, table_header, table_rows

COLUMNS = (*METRICS, "completed")
"""A run's record: its metrics (NaN where undefined), then 1.0 if it completed, else 0.0."""
CHUNK = 1 << 15
"""Runs read back at a time (1.3 MiB of records)."""
_RECORD = 8 * len(COLUMNS)


def sweep_bytes(plan: SweepPlan) -> int:
    """The disk a sweep's table and records take: the header, and per run a record and a row
    as long as the last run's with metrics of 11 characters (``1.23457e-05``) and no message."""
    last = GroupResult({k: np.array([1.23457e-05]) for k in METRICS}, np.ones(1, dtype=bool), [""])
    row = next(table_rows(last, plan.runs - 1, plan))
    return len(table_header(plan).encode()) + plan.runs * (_RECORD + len(row.encode()))


def check_room(folder: Path, plan: SweepPlan) -> None:
    """Refuse a sweep whose table and records would not fit on the file system of ``folder``
    (its nearest existing ancestor)."""
    need, free = sweep_bytes(plan), shutil.disk_usage(existing_ancestor(Path(folder))).free
    if need > free:
        raise InputError(None, None, f"{folder}: a sweep of {plan.runs} runs writes ≈ {need / 1e9:.3g} GB (its "
                                     f"table and each run's record), but {free / 1e9:.3g} GB are free there")


class RunRecords:
    """The runs of ``plan``, appended in run order (:meth:`append`, a sink of
    :func:`coopctl.studies.sweep.run_plan`), its table written to ``table``."""

    def __init__(self, table: Path, plan: SweepPlan):
        self.plan = plan
        self.runs = 0
        self._table = open(table, "x", encoding="utf-8", newline="")
        self._scratch = tempfile.TemporaryFile(dir=Path(table).parent, prefix=".coopctl-runs-")
        self._table.write(table_header(plan))

    def append(self, part: GroupResult) -> None:
        """The next runs' rows and records."""
        self._table.writelines(table_rows(part, self.runs, self.plan))
        block = np.column_stack([*(part.metrics[k] for k in METRICS), part.completed]).astype(np.float64)
        self._scratch.write(np.ascontiguousarray(block).tobytes())
        self.runs += len(part.completed)

    def chunks(self, runs: range) -> Iterator[dict[str, np.ndarray]]:
        """Some runs' records, ``CHUNK`` runs at a time, by column (:data:`COLUMNS`)."""
        self._scratch.flush()
        for start in range(runs.start, runs.stop, CHUNK):
            count = min(CHUNK, runs.stop - start)
            raw = os.pread(self._scratch.fileno(), count * _RECORD, start * _RECORD)
            records = np.frombuffer(raw, dtype=np.float64).reshape(count, len(COLUMNS))
            yield {name: records[:, c] for c, name in enumerate(COLUMNS)}

    def close(self) -> None:
        """Finish the table and let the scratch file go."""
        self._table.close()
        self._scratch.close()

    def __enter__(self) -> RunRecords:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
