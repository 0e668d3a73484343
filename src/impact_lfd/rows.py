"""Append-only JSON-lines row files that survive a killed writer (``ablate``, ``sweep``).

A long job writes one JSON object per line as each piece of work finishes and
skips, on a rerun, the pieces whose rows are already there:

* :func:`read_rows` reads the rows back. A writer killed mid-line leaves a
  truncated last line; it is cut off the file (its work is simply redone),
  and so is any other line that does not parse.
* :class:`RowWriter` appends a row, flushes it and fsyncs the file, so a row
  that was reported written is on disk even if the process or the machine
  dies right after.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from impact_lfd.io import _json_default, _nan_to_none


def encode(row: dict[str, Any]) -> str:
    """One row as a line of strict JSON (NaN -> null), without the newline."""
    return json.dumps(_nan_to_none(row), default=_json_default, allow_nan=False)


def read_rows(path, *, repair: bool = True) -> list[dict[str, Any]]:
    """The rows of ``path`` (none if it does not exist).

    With ``repair`` a truncated last line (no newline: its writer was killed)
    is cut off the file so that the next append starts on a fresh line; lines
    that do not parse as JSON objects are skipped with a warning on stderr.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        if repair:
            with path.open("r+b") as f:
                f.truncate(cut)
                f.flush()
                os.fsync(f.fileno())
        data = data[:cut]
    rows, bad = [], 0
    for line in data.decode("utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(row, dict):
            rows.append(row)
        else:
            bad += 1
    if bad:
        print(f"impact-lfd: {path}: skipped {bad} unreadable line(s); their work is redone", file=sys.stderr)
    return rows


class RowWriter:
    """Appends rows to a JSON-lines file, each flushed and fsynced before :meth:`write` returns.

    Use as a context manager; the file is opened in append mode.
    """

    def __init__(self, path, *, fsync: bool = True):
        self.path = Path(path)
        self.fsync = fsync
        self._f = None

    def __enter__(self) -> RowWriter:
        self._f = self.path.open("a", encoding="utf-8")
        return self

    def write(self, row: dict[str, Any]) -> None:
        assert self._f is not None, "RowWriter used outside its with-block"
        self._f.write(encode(row) + "\n")
        self._f.flush()
        if self.fsync:
            os.fsync(self._f.fileno())

    def __exit__(self, *exc) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
