"""TOML text of plain data (tables, numbers, strings, booleans, lists) for the files identification
writes: the excitation and the identified robot file (Python reads TOML but writes none)."""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence


def _key(name: str) -> str:
    return name if name.replace("_", "").replace("-", "").isalnum() else json.dumps(name)


def value_text(value: object) -> str:
    """One TOML value; a float keeps every digit (``repr``), a table nested in a list is inline."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML holds no {value}")
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {value_text(v)}" for k, v in value.items()) + " }"
    if isinstance(value, Sequence):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    if hasattr(value, "tolist"):                     # numpy numbers and arrays
        return value_text(value.tolist())
    raise TypeError(f"no TOML form for {type(value).__name__}")


def toml_text(data: Mapping, header: str = "", inline: Sequence[str] = ()) -> str:
    """``data`` as a TOML document: keys, then each table under its ``[header]`` (nested
    tables as ``[a.b]``); tables named in ``inline`` (dotted paths) are written inline.
    ``header`` lines start the file as comments."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []

    def table(path: str, body: Mapping) -> None:
        def nested(k: str, v: object) -> bool:
            return isinstance(v, Mapping) and f"{path}.{_key(k)}".lstrip(".") not in inline

        if path:
            lines.extend(["", f"[{path}]"])
        lines.extend(f"{_key(k)} = {value_text(v)}" for k, v in body.items() if not nested(k, v))
        for k, v in body.items():
            if nested(k, v):
                table(f"{path}.{_key(k)}".lstrip("."), v)

    table("", data)
    return "\n".join(lines).lstrip("\n") + "\n"
