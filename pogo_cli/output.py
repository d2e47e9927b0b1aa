"""Rendering rows for stdout: text (aligned), csv, json, markdown, latex.

Machine formats (csv, json) keep full float precision and stable column names;
text and markdown round floats to 6 significant digits for reading.
"""

from __future__ import annotations

import base64
import csv
import datetime
import decimal
import io
import json
import math
import sys
from enum import Enum
from typing import Any, Sequence

FORMATS = ("text", "csv", "json", "markdown", "latex")


class Format(str, Enum):
    """The one output-format type of every command (each accepts the subset it can print)."""

    text = "text"
    csv = "csv"
    json = "json"
    markdown = "markdown"
    latex = "latex"

_NONFINITE_JSON = {math.inf: "Infinity", -math.inf: "-Infinity"}


class JsonValue:
    """A value of a JSON column (SQLite's JSON, PostgreSQL's json/jsonb), parsed.

    Text and csv print it as compact JSON text (keys sorted, as PostgreSQL's
    JSONB would reorder them anyway); ``--format json`` nests it.
    """

    __slots__ = ("value", "size")

    def __init__(self, value: Any, size: int = 0):
        self.value = value
        self.size = size  # bytes of the JSON text it came from

    def __eq__(self, other):
        return isinstance(other, JsonValue) and self.value == other.value

    def __repr__(self):
        return f"JsonValue({self.value!r})"


def json_text(value: Any) -> str:
    """Compact JSON text with sorted keys (inf and nan as JSON's usual Infinity/NaN tokens)."""
    return json.dumps(value, separators=(",", ":"), sort_keys=True, ensure_ascii=False)


def _plain(value: Any, keep_nonfinite: bool) -> Any:
    if hasattr(value, "item") and not isinstance(value, (bytes, bytearray, memoryview)):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return value if keep_nonfinite else None  # NULL for tables and summaries
    if isinstance(value, decimal.Decimal) and not value.is_finite():
        return float("nan" if value.is_nan() else value) if keep_nonfinite else None
    if isinstance(value, (bytearray, memoryview)):
        return bytes(value)
    return value


def _text_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.6g}"
    if isinstance(value, bytes):
        return f"<{len(value)} bytes>"
    if isinstance(value, JsonValue):
        return json_text(value.value)
    return str(value)


def _json_tree(value: Any) -> Any:
    """A JSON-ready value: sorted keys, non-finite floats as strings (PostgreSQL's to_json does so)."""
    if isinstance(value, dict):
        return {str(k): _json_tree(value[k]) for k in sorted(value, key=str)}
    if isinstance(value, (list, tuple)):
        return [_json_tree(v) for v in value]
    return _json_value(value)


def _json_value(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        return _NONFINITE_JSON.get(value, value)
    if isinstance(value, decimal.Decimal):  # PostgreSQL numeric (finite here)
        if value.as_tuple().exponent >= 0:
            return int(value)
        number = float(value)
        return number if math.isfinite(number) else str(value)
    if isinstance(value, bytes):  # sqlite-utils' convention for a BLOB in JSON
        return {"$base64": True, "encoded": base64.b64encode(value).decode("ascii")}
    if isinstance(value, JsonValue):
        return _json_tree(value.value)
    if isinstance(value, (dict, list, tuple)):
        return _json_tree(value)
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    return str(value)


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bytes):  # SQLite's own BLOB literal
        return f"X'{value.hex().upper()}'"
    if isinstance(value, JsonValue):
        return json_text(value.value)
    return str(value)


def render_rows(columns: Sequence[str], rows: Sequence[Sequence[Any]], fmt: str, *,
                keep_nonfinite: bool = False) -> str:
    """Render a table in ``fmt``; the result ends with a newline (or is empty for no columns).

    By default inf, -inf and nan are NULL (blank, or null in JSON), as the
    report tables and run summaries want. With ``keep_nonfinite`` (pogo sql)
    they print as inf, -inf and nan in text and csv, and as the strings
    "Infinity", "-Infinity" and "NaN" in JSON, apart from NULL. In every
    format a BLOB (bytes) is ``<N bytes>`` in text, ``X'0A1B'`` in csv and
    ``{"$base64": true, "encoded": "..."}`` in JSON; a :class:`JsonValue` is
    compact JSON text (keys sorted) in text and csv, nested in JSON.

    ``rows`` may be a 2-D numpy float array (``evaluate.evaluate_designs_table``):
    csv and json then render it whole-array, to the same bytes.
    """
    table = _float_table(rows)
    if table is not None:
        fast = _render_float_table(columns, table, fmt, keep_nonfinite)
        if fast is not None:
            return fast
        rows = table.tolist()  # Python floats, as _plain makes numpy's
    rows = [tuple(_plain(v, keep_nonfinite) for v in row) for row in rows]
    if fmt == "json":
        return json.dumps([dict(zip(columns, (_json_value(v) for v in row))) for row in rows],
                          indent=2, allow_nan=False) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_cell(v) for v in row])
        return buf.getvalue()
    cells = [[_text_cell(v) for v in row] for row in rows]
    if fmt == "markdown":
        lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in cells]
        return "\n".join(lines) + "\n"
    if fmt == "latex":
        esc = lambda s: s.replace("_", r"\_").replace("%", r"\%")  # noqa: E731
        lines = [r"\begin{tabular}{" + "l" * len(columns) + "}", r"\hline",
                 " & ".join(esc(c) for c in columns) + r" \\", r"\hline"]
        lines += [" & ".join(esc(c) for c in r) + r" \\" for r in cells]
        lines += [r"\hline", r"\end{tabular}"]
        return "\n".join(lines) + "\n"
    if fmt != "text":
        raise ValueError(f"unknown format {fmt!r}")
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]
    numeric = [all(_is_number(row[i]) for row in rows) and rows for i in range(len(columns))]

    def line(values):
        return "  ".join(v.rjust(w) if num else v.ljust(w)
                         for v, w, num in zip(values, widths, numeric)).rstrip()

    return "\n".join([line(columns)] + [line(r) for r in cells]) + "\n"


def _float_table(rows: Any):
    """``rows`` if it is a 2-D float32/float64 numpy array, else None (numpy is not imported here:
    the CLI imports this module for ``pogo --help``)."""
    numpy = sys.modules.get("numpy")
    if numpy is None or not isinstance(rows, numpy.ndarray) or rows.ndim != 2:
        return None
    return rows if rows.dtype in (numpy.float64, numpy.float32) else None


def _render_float_table(columns: Sequence[str], table, fmt: str, keep_nonfinite: bool) -> str | None:
    """csv or json of a float array, byte for byte what the row-by-row path writes (None: use that).

    A finite float's cell is its repr in both (csv.writer quotes nothing in one, json.dumps
    writes float.__repr__); a non-finite one is blank in csv (inf/nan with ``keep_nonfinite``)
    and sends json to the row-by-row path.
    """
    # numpy only for an array table: the CLI imports this module for `pogo --help`, never numpy.
    import numpy as np

    n, width = table.shape
    finite = np.isfinite(table)
    if fmt == "csv" and width >= 2:  # csv.writer writes a lone empty field as ""
        cells = _repr_cells(table)
        if not keep_nonfinite:
            for index in np.flatnonzero(~finite).tolist():
                cells[index] = ""
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(columns)
        body = "\n".join(map(",".join, zip(*[iter(cells)] * width)))
        return buf.getvalue() + body + ("\n" if n else "")
    if (fmt == "json" and width >= 1 and width == len(columns) and len(set(columns)) == width
            and all(type(c) is str for c in columns) and finite.all()):
        if n == 0:
            return "[]\n"
        fields = ",\n".join("    " + json.dumps(c).replace("%", "%%") + ": %s" for c in columns)
        record = "  {\n" + fields + "\n  }"
        return "[\n" + (",\n".join([record] * n) % tuple(_repr_cells(table))) + "\n]\n"
    return None


def _repr_cells(table) -> list[str]:
    """``repr`` of every float of a 2-D array, row by row.

    repr is most of the cost, so a column with few distinct values (a
    constant, a time on the 1 ms grid) formats each distinct value once;
    values are told apart by their bits, so 0.0 and -0.0 stay apart.
    """
    # numpy only for an array table: the CLI imports this module for `pogo --help`, never numpy.
    import numpy as np

    n, width = table.shape
    bits = np.ascontiguousarray(table).view(f"i{table.itemsize}")
    cells = np.empty((n, width), dtype=object)
    for j in range(width):
        column = table[:, j]
        distinct, first, inverse = np.unique(bits[:, j], return_index=True, return_inverse=True)
        if len(distinct) > n // 2:
            cells[:, j] = list(map(float.__repr__, column.tolist()))
        else:
            cells[:, j] = np.array(list(map(float.__repr__, column[first].tolist())), dtype=object)[inverse]
    return cells.ravel().tolist()


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float, decimal.Decimal)) and not isinstance(value, bool)
            or value is None)
