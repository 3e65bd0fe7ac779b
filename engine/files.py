"""Writing output files so that nothing is lost: atomically, never over an input, in run folders.

Owns the temporary-file-and-rename write, the check that an output path is not one of the files
a command read, and the naming of new run folders. It decides no contents.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path

from grammar.errors import GroundplanError

__all__ = ["OverwriteError", "atomic_output", "write_atomic", "refuse_inputs", "new_run_folder",
           "check_run_folder", "remove_stale"]

# The installed packages: no run folder may be inside one.
_PACKAGES = tuple(Path(__file__).resolve().parent.parent / name
                  for name in ("engine", "grammar", "console", "bench"))


class OverwriteError(GroundplanError, ValueError):
    """An output would replace one of the command's own input files."""


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to, renamed over ``path`` when the block ends.

    A reader sees the old file or the new one, never half of one; a failure in the block leaves
    the old file and removes the temporary one. The temporary name keeps ``path``'s suffix (some
    writers choose the format by it) and the file gets the user's umask, like any new file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}-{secrets.token_hex(4)}{path.suffix}")
    os.close(os.open(temporary, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


def write_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see ``atomic_output``); returns ``path``."""
    with atomic_output(path) as temporary:
        temporary.write_bytes(data)
    return Path(path)


def refuse_inputs(outputs: Iterable[Path], inputs: Iterable[Path | None]) -> None:
    """Raise OverwriteError when an output path is (resolves to) one of the input files."""
    read = {Path(p).resolve() for p in inputs if p is not None and Path(p).exists()}
    for output in outputs:
        if output.exists() and output.resolve() in read:
            raise OverwriteError(f"{output}: refusing to overwrite an input of this command; "
                                 f"choose another output folder")


def new_run_folder(parent: Path, name: str) -> Path:
    """A folder under ``parent`` that does not exist yet, named for ``name`` and the time.

    The folder itself is not created (the first file written makes it).
    """
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(parent) / f"{stamp}-{name}".replace(" ", "-")
    folder, n = base, 1
    while folder.exists():
        n += 1
        folder = base.with_name(f"{base.name}-{n}")
    return folder


def check_run_folder(folder: Path | str) -> Path:
    """``folder`` as a run folder, or OverwriteError: not empty text, not inside groundplan."""
    if not str(folder).strip():
        raise OverwriteError("the output folder is empty text: name a folder, or leave --out "
                             "out for a new one under ./runs/")
    resolved = Path(folder).resolve()
    for package in _PACKAGES:
        if resolved == package or package in resolved.parents:
            raise OverwriteError(f"{folder}: refusing to write a run inside the installed "
                                 f"package {package}; choose another output folder")
    return Path(folder)


def remove_stale(folder: Path, names: Iterable[str], written: Iterable[str]) -> tuple[str, ...]:
    """Remove the files of ``names`` in ``folder`` that this run did not write (a run folder
    holds one run's files); returns the names removed."""
    kept = set(written)
    removed = []
    for name in names:
        if name not in kept and (Path(folder) / name).is_file():
            os.unlink(Path(folder) / name)
            removed.append(name)
    return tuple(removed)
