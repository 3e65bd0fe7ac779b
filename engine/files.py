"""Writing output files so that nothing is lost: atomically, and never over an input.

Owns the temporary-file-and-rename write and the check that an output path is not one of the
files a command read. It decides no file names and no contents.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from grammar.errors import GroundplanError

__all__ = ["OverwriteError", "write_atomic", "refuse_inputs"]


class OverwriteError(GroundplanError, ValueError):
    """An output would replace one of the command's own input files."""


def write_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    A reader sees the old file or the new one, never half of one, and a failure leaves the old.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return path


def refuse_inputs(outputs: Iterable[Path], inputs: Iterable[Path | None]) -> None:
    """Raise OverwriteError when an output path is (resolves to) one of the input files."""
    read = {Path(p).resolve() for p in inputs if p is not None and Path(p).exists()}
    for output in outputs:
        if output.exists() and output.resolve() in read:
            raise OverwriteError(f"{output}: refusing to overwrite an input of this command; "
                                 f"choose another output folder")
