"""The bench's rows as text and as JSON Lines, one line per row, written as each row arrives.

A table whose widths waited for the last row would print nothing until every case had run, so the
columns are fixed: the name column fits the chosen names, the others are wide enough for the usual
values and a longer value pushes the rest of its line along. It formats; it times nothing.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

from bench.harness import Failure, Row

__all__ = ["Table", "json_line"]

_HEADER = ("size", "median", "baseline", "baseline median", "ratio", "growth")
_WIDTHS = (26, 10, 42, 17, 20)


def _ratio(ratio: float) -> str:
    """Ours over the baseline's time, and how many times faster or slower that is."""
    if ratio < 1:
        return f"{ratio:.3g}x ({1 / ratio:.3g}x faster)"
    return f"{ratio:.3g}x"


def _growth(row) -> str:
    """``n^1.05 (100-600)``: the time's fitted exponent over the sizes it was fitted on."""
    if row.exponent is None:
        return "-"
    low, high = row.exponent_over
    return f"n^{row.exponent:.2f} ({low:g}-{high:g})"


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * 1000:.1f} ms"


class Table:
    """The text form: a header, then one line per row; ``names`` sets the first column's width."""

    def __init__(self, names: Sequence[str]) -> None:
        self._width = max([len("name"), *(len(n) for n in names)])

    def _line(self, name: str, cells: Sequence[str]) -> str:
        padded = [c.ljust(w) for c, w in zip(cells, _WIDTHS)] + list(cells[len(_WIDTHS):])
        return "  ".join([name.ljust(self._width), *padded]).rstrip() + "\n"

    def header(self) -> str:
        return self._line("name", _HEADER)

    def row(self, row: Row) -> str:
        if isinstance(row, Failure):
            return f"{row.name.ljust(self._width)}  failed: {row.error}\n"
        return self._line(row.name, (
            row.size, _ms(row.median_s), row.baseline or "-", _ms(row.baseline_median_s),
            "-" if row.ratio is None else _ratio(row.ratio), _growth(row)))


def json_line(row: Row) -> str:
    """One row as one line of JSON (JSON Lines): a Result's fields, or a Failure's name and error."""
    return json.dumps(row.to_json()) + "\n"
