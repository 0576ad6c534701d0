"""What is wrong with a log: :class:`LogFormatError` (refused) and :class:`LogFormatWarning` (read, maybe damaged).

Both messages start with where the problem is (``path:line: column K:``, the parts that are known).
"""

from __future__ import annotations

__all__ = ["LogFormatError", "LogFormatWarning"]


def _where(path, line, column=None) -> str:
    """``path:line: column K`` (the parts that are known) for a message's prefix."""
    where = "" if path is None else f"{path}"
    if line is not None:
        where = f"{where}:{line}" if where else f"line {line}"
    if column is not None:
        where = f"{where}: column {column}" if where else f"column {column}"
    return where


class LogFormatError(ValueError):
    """A log file or log arrays that cannot be read as a log.

    The message starts with where the problem is: ``path:line:`` and, for a
    problem in one cell, ``column K:`` (the cell's column, 1-based).

    Attributes
    ----------
    line : int or None
        1-based line of the file where the problem is (the header is line 1).
    path : path-like or None
        The file.
    column : int or None
        1-based number of the file column where the problem is, if it is in
        one column.
    column_name : str or None
        That column's name in the file's header (``""`` for an unnamed one).
    """

    def __init__(
        self,
        message: str,
        line: int | None = None,
        path=None,
        column: int | None = None,
        column_name: str | None = None,
    ):
        where = _where(path, line, column)
        super().__init__(f"{where}: {message}" if where else message)
        self.line = line
        self.path = path
        self.column = column
        self.column_name = column_name


class LogFormatWarning(UserWarning):
    """A log file that was read but may be damaged: its last line has no line ending.

    Such a file may have been cut short inside its last line, which would make
    that line's last value wrong (``31`` cut to ``3``); or it was written by a
    tool that omits the final line ending, which is valid. Nothing in the file
    tells the two apart, so :func:`read_log` warns rather than refuses.
    ``line`` and ``path`` are as in :class:`LogFormatError`.
    """

    def __init__(self, message: str, line: int | None = None, path=None):
        where = _where(path, line)
        super().__init__(f"{where}: {message}" if where else message)
        self.line = line
        self.path = path
