"""Reading one TOML table against its declared keys, every error of a file collected.

A :class:`Section` reads each value through its :class:`~coopctl.scenario.keys.Key` (kind,
default, range) and refuses a key the table does not declare, with "did you mean" when one
is close. A refusal is an :class:`InputError` naming the file and the key; the checks of a
file run under :func:`collected`, each independent part in :meth:`Section.attempt`, so that
one error does not hide the next: the file is refused once, with all of them
(:class:`InputErrors`, at most :data:`LIMIT`). What depends on a refused value is skipped
(:func:`depends_on`), not refused again.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import numpy as np

from coopctl.model_format.errors import InputError, InputErrors
from coopctl.scenario.keys import GAIN, REQUIRED, TABLE, TABLES, Derived, Key, Table

LIMIT = 20
"""Errors of one file reported at once."""
SHORT_LIST = 10
"""An unknown key of a table of at most this many keys is told them all."""
_FROM_KEY = object()
T = TypeVar("T")


class Reported(Exception):
    """A check stopped because a value it needs was refused (and reported) already."""


def depends_on(*values: object) -> None:
    """Stop the check when one of ``values`` — results of :meth:`Section.attempt` — is None:
    its own check failed and said why."""
    if any(value is None for value in values):
        raise Reported


class Problems:
    """The errors of one file, in the order found (repeats said once)."""

    def __init__(self):
        self.errors: list[InputError] = []
        self.more = 0

    def add(self, error: InputError) -> None:
        for one in error.errors if isinstance(error, InputErrors) else (error,):
            if any(str(one) == str(known) for known in self.errors):
                continue
            if len(self.errors) < LIMIT:
                self.errors.append(one)
            else:
                self.more += 1
        if isinstance(error, InputErrors):
            self.more += error.more

    def attempt(self, check: Callable[..., T], *args, **kwargs) -> T | None:
        """``check(*args, **kwargs)``, or None when it refused (the error recorded)."""
        try:
            return check(*args, **kwargs)
        except Reported:
            return None
        except InputError as error:
            self.add(error)
            return None


@contextmanager
def collected() -> Iterator[Problems]:
    """Run a file's checks; on leaving, raise :class:`InputErrors` with what they refused."""
    problems = Problems()
    try:
        yield problems
    except Reported:
        pass
    except InputError as error:
        problems.add(error)
    if problems.errors:
        raise InputErrors(problems.errors, problems.more)


class Section:
    """One TOML table at ``path`` of ``source``, read against ``table``. ``origins`` maps keys
    set by command-line options (``"controller.Gamma"``) to the option (``"--gamma"``), so
    that an error in such a value names the option, not the file."""

    def __init__(self, data: object, source: Path, path: str, table: Table, problems: Problems,
                 origins: Mapping[str, str] | None = None):
        self.source, self.path, self.table, self.problems = source, path, table, problems
        self.origins = dict(origins or {})
        self.variant: str | None = None
        self.misspelt: set[str] = set()            # declared keys an unknown key is taken for
        if not isinstance(data, Mapping):
            raise self._error(path, f"expected a table, got {data!r}")
        self.data = data
        names = table.names()
        for name in data:
            if name not in names:
                problems.add(self.error(name, self._unknown(name, names)))

    def _unknown(self, name: str, names: Sequence[str]) -> str:
        close = difflib.get_close_matches(name, names, n=1) or \
            [n for n in names if n.lower() == name.lower()]
        noun = self.table.noun
        if not close:
            listed = f"; expected one of {', '.join(names)}" if len(names) <= SHORT_LIST else ""
            return f"unknown {noun} {name}{listed}"
        self.misspelt.add(close[0])
        return f"unknown {noun} {name}; did you mean {close[0]}?"

    def _error(self, key: str, reason: str) -> InputError:
        if key in self.origins:
            return InputError(f"option {self.origins[key]}", None, reason)
        return InputError(self.source, key or None, reason)

    def dotted(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, reason: str) -> InputError:
        return self._error(self.dotted(name), reason)

    def attempt(self, check: Callable[..., T], *args, **kwargs) -> T | None:
        return self.problems.attempt(check, *args, **kwargs)

    def has(self, name: str) -> bool:
        return name in self.data

    def key(self, name: str) -> Key:
        return self.table.key(name, self.variant)

    def raw(self, name: str, default=_FROM_KEY):
        """The value of ``name`` as written, or its default (the declared one unless given)."""
        if name in self.data:
            return self.data[name]
        if name in self.misspelt:
            raise Reported                        # "did you mean" said it
        if default is _FROM_KEY:
            default = self.key(name).default
        if default is REQUIRED:
            qualifier = self.key(name).required
            raise self.error(name, "missing key" + (f" (required {qualifier})" if qualifier else ""))
        if isinstance(default, Derived):
            raise TypeError(f"{self.dotted(name)}: the default is computed; the validator passes it")
        return default

    def _in_range(self, name: str, value: float, prefix: str = "") -> None:
        refusal = self.key(name).range.refusal(value) if self.key(name).range else None
        if refusal:
            raise self.error(name, prefix + refusal)

    def number(self, name: str, default=_FROM_KEY) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(name, f"expected a finite number, got {value!r}")
        self._in_range(name, value)
        return float(value)

    def integer(self, name: str, default=_FROM_KEY) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        self._in_range(name, value)
        return value

    def vector(self, name: str, size: int | None, default=_FROM_KEY, unbounded: bool = False) -> np.ndarray:
        """A list of finite numbers (of ``size``, when given), each in the key's range;
        ``unbounded``: +inf allowed too (a limit that is none)."""
        value = self.raw(name, default)
        if (not isinstance(value, (list, tuple, np.ndarray)) or
                any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise self.error(name, f"expected a list of numbers, got {value!r}")
        if size is not None and len(value) != size:
            raise self.error(name, f"expected {size} numbers, got {len(value)}")
        array = np.array(value, dtype=float)
        if not np.all(np.isfinite(array) | (unbounded & (array == np.inf))):
            raise self.error(name, "entries must be finite" + (" or inf" if unbounded else ""))
        for entry in array:
            self._in_range(name, float(entry), "values ")
        return array

    def choice(self, name: str, options: Sequence[str] | None = None, default=_FROM_KEY) -> str:
        """One of ``options`` (default: the key's)."""
        options = self.key(name).options if options is None else options
        value = self.raw(name, default)
        if value not in options:
            raise self.error(name, f"expected one of {', '.join(options)}, got {value!r}")
        return value

    def boolean(self, name: str, default=_FROM_KEY) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def text(self, name: str, default=_FROM_KEY) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {value!r}")
        return value

    def gain(self, name: str, n: int, default=_FROM_KEY) -> np.ndarray:
        """A gain as a number (× I), a list (diagonal) or an n×n matrix; symmetric positive
        definite, or semi-definite when its range is closed at 0."""
        if self.key(name).kind != GAIN:
            raise TypeError(f"{self.dotted(name)} is not a gain")
        value = self.raw(name, default)
        numeric = isinstance(value, (list, tuple, int, float)) and not isinstance(value, bool)
        try:
            array = np.array(value, dtype=float) if numeric else None
        except (TypeError, ValueError):
            array = None
        if array is None or array.ndim > 2 or not np.all(np.isfinite(array)):
            raise self.error(name, f"expected a number, a list of {n} or a {n}×{n} matrix, got {value!r}")
        if array.ndim == 0:
            matrix = float(array) * np.eye(n)
        elif array.ndim == 1 and array.shape == (n,):
            matrix = np.diag(array)
        elif array.shape == (n, n):
            matrix = array
        else:
            raise self.error(name, f"wrong shape {array.shape}: expected a number, a list of {n} "
                                   f"or a {n}×{n} matrix")
        scale = max(1.0, np.abs(matrix).max())
        if np.abs(matrix - matrix.T).max() > 1e-12 * scale:
            raise self.error(name, "gain matrix must be symmetric")
        lowest = np.linalg.eigvalsh(matrix).min()
        if not self.key(name).range.low_open and lowest < -1e-12 * scale:
            raise self.error(name, "gain must be positive semi-definite")
        if self.key(name).range.low_open and lowest <= 0:
            raise self.error(name, "gain must be positive definite")
        return matrix

    def select(self) -> str:
        """The value of the table's selector (``force_law``, ``type``); a key of another of its
        variants is refused, naming the variant it belongs to."""
        selector = self.table.variants.selector
        value = self.choice(selector, tuple(self.table.variants.keys))
        self.variant = value
        for name in self.data:
            owners = self.table.owners(name)
            if owners and value not in owners:
                said = " or ".join(f'"{owner}"' for owner in owners)
                self.problems.add(self.error(name, f'belongs to {selector} = {said} (the {selector} '
                                                   f'here is "{value}")'))
        return value

    def section(self, name: str) -> Section:
        """The table ``name`` (an empty one when it may be left out)."""
        key = self.key(name)
        if key.kind != TABLE:
            raise TypeError(f"{self.dotted(name)} is not a table")
        if name not in self.data and key.default is REQUIRED:
            if name in self.misspelt:
                raise Reported
            needed = key.table.required()
            raise self.error(name, "missing table" + (f" (it needs {needed})" if needed else ""))
        return Section(self.data.get(name, {}), self.source, self.dotted(name), key.table, self.problems,
                       self.origins)

    def tables(self, name: str, minimum: int, reason: str) -> list[Section]:
        """The array of tables ``name`` (``[[robot]]``), at least ``minimum`` (``reason`` if
        fewer); a table of it that is not one is refused on its own."""
        key = self.key(name)
        if key.kind != TABLES:
            raise TypeError(f"{self.dotted(name)} is not an array of tables")
        if name in self.misspelt and name not in self.data:
            raise Reported
        entries = self.data.get(name)
        if not isinstance(entries, list) or len(entries) < minimum:
            raise self.error(name, reason + (f"; each needs {key.table.required()}" if entries is None else ""))
        return [self.attempt(Section, data, self.source, f"{self.dotted(name)}[{i}]", key.table,
                             self.problems, self.origins) for i, data in enumerate(entries)]
