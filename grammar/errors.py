"""The root of groundplan's exceptions, and the syntax errors of its languages.

Every layer raises subclasses of GroundplanError, so a face can tell our errors from its own bugs.
This module formats messages; it does not decide what went wrong (grammar/parse.py does).
"""

from __future__ import annotations

import unicodedata

__all__ = ["GroundplanError", "RMPLSyntaxError", "NotUTF8Error", "caret_under", "display_width",
           "tail_lines", "utf8_text"]


def display_width(text: str) -> int:
    """How many terminal cells ``text`` takes: two for a wide (CJK) character, none for a
    combining mark or a format character, one for the rest.

    >>> display_width("植物 ok"), display_width("é")
    (7, 1)
    """
    return sum(0 if unicodedata.combining(ch) or unicodedata.category(ch) in ("Mn", "Me", "Cf")
               else 2 if unicodedata.east_asian_width(ch) in ("W", "F") else 1 for ch in text)


def caret_under(source_line: str, column: int, width: int) -> str:
    r"""Spaces (tabs where the source has tabs) up to ``column``, then carets under the
    ``width`` characters from there, kept within the line; both in display cells, so that a
    wide character gets two carets.

    >>> caret_under("\tab cd", 5, 2)
    '\t   ^^'
    >>> caret_under("(a 植物)", 4, 2)
    '   ^^^^'
    """
    prefix = source_line[: column - 1]
    pad = "".join("\t" if ch == "\t" else " " * display_width(ch) for ch in prefix)
    span = source_line[column - 1: column - 1 + max(1, width)]
    return pad + "^" * max(1, display_width(span))


def tail_lines(expected: str, hint: str) -> list[str]:
    """The ``expected:`` and ``hint:`` lines that close every located error message."""
    return ([f"  expected: {expected}"] if expected else []) + ([f"  hint: {hint}"] if hint else [])


class GroundplanError(Exception):
    """Base class of every error groundplan raises on purpose."""


class RMPLSyntaxError(GroundplanError, ValueError):
    """RMPL text that is not a valid program, with the place and the words to fix it.

    Parameters
    ----------
    message
        What is wrong, in one line ("unknown option :lower-bond in (simple ...)").
    file, line, column
        Where: 1-based line and column of the offending text.
    source_line
        The text of that line, shown with a caret under the offending token.
    width
        How many characters the caret covers (at least one).
    expected
        What would have been valid there, in words; empty when it says nothing useful.
    hint
        A did-you-mean or the fix for a known slip; empty when there is none.

    Examples
    --------
    >>> e = RMPLSyntaxError("unknown form", "a.rmpl", 1, 2, "(defclas x () ())", width=7,
    ...                     hint="did you mean defclass?")
    >>> print(e)
    a.rmpl:1:2: error: unknown form
        1 | (defclas x () ())
          |  ^^^^^^^
      hint: did you mean defclass?
    """

    def __init__(
        self,
        message: str,
        file: str,
        line: int,
        column: int,
        source_line: str,
        *,
        width: int = 1,
        expected: str = "",
        hint: str = "",
    ) -> None:
        self.message = message
        self.file = file
        self.line = line
        self.column = column
        self.source_line = source_line
        self.width = max(1, width)
        self.expected = expected
        self.hint = hint
        super().__init__(str(self))

    @property
    def location(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"

    @property
    def caret(self) -> str:
        """Spaces (tabs where the source has tabs) up to the column, then the carets."""
        return caret_under(self.source_line, self.column, self.width)

    def __str__(self) -> str:
        gutter = f"{self.line:>5}"
        return "\n".join([
            f"{self.location}: error: {self.message}",
            f"{gutter} | {self.source_line}",
            f"{' ' * len(gutter)} | {self.caret}",
            *tail_lines(self.expected, self.hint),
        ])

    def __reduce__(self):
        return (
            _rebuild_syntax_error,
            (self.message, self.file, self.line, self.column, self.source_line,
             self.width, self.expected, self.hint),
        )


def _rebuild_syntax_error(message, file, line, column, source_line, width, expected, hint):
    return RMPLSyntaxError(message, file, line, column, source_line,
                           width=width, expected=expected, hint=hint)


class NotUTF8Error(GroundplanError, ValueError):
    """A file that should be text and is not UTF-8; the message names file:line:column."""

    def __init__(self, file: str, line: int, column: int, byte: int) -> None:
        self.file, self.line, self.column = file, line, column
        super().__init__(f"{file}:{line}:{column}: error: byte 0x{byte:02x} is not UTF-8 text "
                         "(save the file as UTF-8)")


def utf8_text(data: bytes, file: str) -> str:
    """``data`` decoded as UTF-8, or NotUTF8Error at the first byte that is not.

    >>> utf8_text(b"ok\\nb\\xffd", "v.yaml")
    Traceback (most recent call last):
    ...
    grammar.errors.NotUTF8Error: v.yaml:2:2: error: byte 0xff is not UTF-8 text (save the file as UTF-8)
    """
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        before = data[: error.start].decode("utf-8", errors="replace")
        line = before.count("\n") + 1
        column = len(before) - (before.rfind("\n") + 1) + 1
        raise NotUTF8Error(file, line, column, data[error.start]) from None
