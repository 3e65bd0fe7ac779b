"""Writing output files so that nothing is lost: atomically, never over an input, in folders
that say they are groundplan's.

Owns the temporary-file-and-rename write, the check that an output path is not one of the files
a command read, where an output folder lies (and whether it may be written there), the manifest
that makes a folder a run or export folder, and the naming of new run folders. It decides no
contents, and removes or replaces no file a manifest does not list.
"""

from __future__ import annotations

import contextlib
import datetime
import enum
import json
import os
import secrets
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from grammar.errors import GroundplanError

__all__ = ["OverwriteError", "FolderError", "TargetError", "MANIFEST", "FolderKind", "Manifest",
           "Target", "atomic_output", "write_atomic", "refuse_inputs", "new_run_folder",
           "check_run_folder", "check_target", "read_manifest", "open_folder", "record_folder"]

# The installed packages: no run folder may be inside one.
_PACKAGES = tuple(Path(__file__).resolve().parent.parent / name
                  for name in ("engine", "grammar", "console", "bench"))

# The file that makes a folder groundplan's (docs/formats.md, "Run and export folders").
MANIFEST = ".groundplan-run.json"


class OverwriteError(GroundplanError, ValueError):
    """An output would replace one of the command's own input files."""


class FolderError(OverwriteError):
    """An output folder that holds files groundplan did not write there."""


class TargetError(GroundplanError, ValueError):
    """A path outside the folders a command may reach (a replayed session's, say)."""


class FolderKind(enum.Enum):
    """What wrote a folder: a mission's run, or an ``export`` of one."""

    RUN = "run"
    EXPORT = "export"


@dataclass(frozen=True)
class Manifest:
    """A folder's manifest: what wrote it and the names of the files groundplan wrote there
    (or, while a write is under way, may write)."""

    kind: FolderKind
    files: tuple[str, ...]


@dataclass(frozen=True)
class Target:
    """Where a path given to a command lies: absolute, links resolved, and whether it is
    outside the working folder (which a face says plainly)."""

    path: Path
    outside: bool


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


def check_target(path: Path | str, *, working: Path | None = None,
                 within: Sequence[Path] | None = None) -> Target:
    """Where ``path`` lies, relative paths taken from ``working`` (default the current folder).

    ``within``, when given, are the only folders the path may be in (a replayed session's
    folder, and those its command line allows): anywhere else is refused.

    Raises
    ------
    TargetError
        For a path outside every folder of ``within``, named by its absolute path.
    """
    working = (Path(working) if working is not None else Path.cwd()).resolve()
    resolved = (working / Path(os.path.expanduser(os.fspath(path)))).resolve()

    def inside(folder: Path) -> bool:
        return resolved == folder or folder in resolved.parents

    if within is not None:
        allowed = [Path(folder).resolve() for folder in within]
        if not any(inside(folder) for folder in allowed):
            raise TargetError(f"{resolved}: refusing to reach outside "
                              f"{' and '.join(str(folder) for folder in allowed)}; "
                              f"a session stays inside its own folder")
    return Target(resolved, not inside(working))


def read_manifest(folder: Path) -> Manifest | None:
    """The manifest of ``folder``; None when it has none, or one that is not groundplan's
    (a folder with such a file is treated as one groundplan did not write)."""
    path = Path(folder) / MANIFEST
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        kind = FolderKind(document["kind"])
        files = document["files"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(files, list) or not all(isinstance(name, str) for name in files):
        return None
    # A name is a file of the folder itself: nothing a manifest says reaches elsewhere.
    return Manifest(kind, tuple(name for name in files
                                if name and name == Path(name).name and name not in (".", "..")))


def record_folder(folder: Path, kind: FolderKind, files: Iterable[str]) -> Path:
    """Write ``folder``'s manifest (atomically): groundplan wrote, or is writing, ``files``."""
    names = sorted({Path(name).name for name in files})
    document = {"kind": kind.value, "files": names}
    return write_atomic(Path(folder) / MANIFEST, (json.dumps(document, indent=2) + "\n").encode())


def open_folder(folder: Path, kind: FolderKind, names: Sequence[str], *,
                force: bool = False) -> Manifest | None:
    """Ready ``folder`` for a new write of the files ``names`` (every name the writer may
    write): the files an earlier manifest of the same kind lists are removed, and the manifest
    then claims ``names`` until ``record_folder`` says what was written. Returns the earlier
    manifest (None for a new or empty folder).

    A folder that is not empty and has no manifest, has one of the other kind, or holds a file
    under one of ``names`` that its manifest does not list, is refused; with ``force`` it is
    written all the same, the files under ``names`` replaced and nothing removed.

    Raises
    ------
    FolderError
        For a folder refused, naming why; or a path that is a file, not a folder.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise FolderError(f"{folder}: is a file, not a folder; choose a folder to write into")
    present = ({p.name for p in folder.iterdir()} - {MANIFEST}) if folder.is_dir() else set()
    manifest = read_manifest(folder) if folder.is_dir() else None
    if not force:
        _refuse_foreign(folder, kind, names, present, manifest)
    if manifest is not None and manifest.kind is kind:
        for name in sorted(set(manifest.files) & set(names)):
            path = folder / name
            if path.is_file() or path.is_symlink():
                os.unlink(path)
    record_folder(folder, kind, names)
    return manifest


def _refuse_foreign(folder: Path, kind: FolderKind, names: Sequence[str], present: set[str],
                    manifest: Manifest | None) -> None:
    what = "a run" if kind is FolderKind.RUN else "an export"
    force = ("; choose a new or empty folder" if kind is FolderKind.EXPORT else
             "; choose a new or empty folder, or pass --force to write there all the same "
             "(replacing the files a run writes, removing none)")
    if manifest is None:
        if present:
            shown = ", ".join(sorted(present)[:5]) + (", ..." if len(present) > 5 else "")
            raise FolderError(f"{folder}: refusing to write {what} into a folder that is not "
                              f"empty and was not written by groundplan (no {MANIFEST}; it "
                              f"holds {shown}){force}")
        return
    if manifest.kind is not kind:
        raise FolderError(f"{folder}: refusing to write {what} into a groundplan "
                          f"{manifest.kind.value} folder{force}")
    foreign = sorted((present & set(names)) - set(manifest.files))
    if foreign:
        raise FolderError(f"{folder}: refusing to replace {', '.join(foreign)}, which "
                          f"groundplan did not write there{force}")
