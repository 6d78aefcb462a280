"""Bounds the generator and the runtime must agree on."""
from __future__ import annotations

import re

NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]{0,63}")
"""Robot and scenario names are safe identifiers: they name model and results folders."""
MAX_COND_J_E = 1e6
"""cond(J_e) above which the runtime stops a run as singular (the monitor's default bound):
a robot whose J_e is worse than this in its best configuration can never run."""
MAX_RUNS = 10**9
"""The runs of one sweep (``--n``, a sweep file's points × ``runs_per_point``). A sweep's runs
stream to disk, so its memory does not grow with them; what it costs is disk — its table's row
and its record, ≈ 100 B a run, 100 GB here (checked against the free space before it runs) —
and time: 10⁹ runs at the 10²–10³ runs/s of two cores take months."""
MAX_SEED = 2**63 - 1
"""A sweep's seed is a 64-bit integer (what other tools read from its summary)."""
