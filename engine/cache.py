"""Checked cache entries: files that hold data only, their key and a digest of their content.

Owns the two formats every cache entry is written in (numpy ``.npz`` read with
``allow_pickle=False``, and JSON), the check on read (format, key, SHA-256 of the content), the
typed error a damaged entry raises, and the one line a command says when it rebuilt an entry or
could not keep one. It knows nothing of what an entry holds and never runs code from a file.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TypeVar

import numpy as np

from grammar.errors import GroundplanError

from engine.files import atomic_output, write_atomic

__all__ = ["FORMAT", "DamagedEntry", "rebuilt_note", "library_versions", "read_arrays",
           "check_arrays", "write_arrays", "read_document", "write_document", "unwritable_note"]

FORMAT = "groundplan-cache-entry-1"

# The array of an .npz entry that holds its format, key and digest (as JSON text).
_HEADER = "_entry"

T = TypeVar("T")


class DamagedEntry(GroundplanError, ValueError):
    """A cache entry that cannot be trusted: unreadable, another key's, or not its own digest."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = Path(path)
        self.reason = reason


def rebuilt_note(damage: DamagedEntry) -> str:
    """The line a command says after rebuilding a damaged entry."""
    return f"cache: {damage.path.name} was damaged ({damage.reason}): rebuilt"


def library_versions(*modules: str) -> str:
    """The versions of the named libraries (shapely with its GEOS), for cache keys.

    >>> "numpy" in library_versions("numpy")
    True
    """
    parts = []
    for name in modules:
        module = importlib.import_module(name)
        parts.append(f"{name} {getattr(module, '__version__', '')}")
        if name == "shapely":
            parts.append(f"GEOS {module.geos_version_string}")
    return "; ".join(parts)


def _array_digest(arrays: Mapping[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.reshape(-1).view(np.uint8))
    return digest.hexdigest()


def _check(path: Path, header: object, key: str, digest: str) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise DamagedEntry(path, "not a groundplan cache entry")
    if header.get("key") != key:
        raise DamagedEntry(path, "it holds another key's entry")
    if header.get("sha256") != digest:
        raise DamagedEntry(path, "its content does not match its digest")


def read_arrays(path: Path, key: str) -> dict[str, np.ndarray] | None:
    """The arrays of the ``.npz`` entry at ``path`` for ``key``, or None when there is none.

    Raises
    ------
    DamagedEntry
        When the file is not an npz of plain arrays (truncated, random bytes, empty, pickled
        objects), holds another key's entry, or its arrays do not match its digest.
    """
    path = Path(path)
    arrays = _read_npz(path, lambda stored: {name: stored[name] for name in stored.files})
    if arrays is None:
        return None
    if _HEADER not in arrays or arrays[_HEADER].dtype.kind != "U":
        raise DamagedEntry(path, "not a groundplan cache entry")
    try:
        header = json.loads(str(arrays.pop(_HEADER)))
    except ValueError:
        raise DamagedEntry(path, "not a groundplan cache entry") from None
    _check(path, header, key, _array_digest(arrays))
    return arrays


def check_arrays(path: Path, key: str) -> bool:
    """Whether there is an ``.npz`` entry at ``path`` for ``key``, reading only its header.

    Its arrays' digest is checked when read_arrays reads them; this is what a caller that reads
    them later (or never) can afford now.

    Raises
    ------
    DamagedEntry
        When the file is not an npz archive (truncated, random bytes, empty), not an entry, or
        another key's.
    """
    path = Path(path)

    def header_of(stored: np.lib.npyio.NpzFile) -> object:
        if _HEADER not in stored.files:
            raise DamagedEntry(path, "not a groundplan cache entry")
        return json.loads(str(stored[_HEADER]))

    header = _read_npz(path, header_of)
    if header is None:
        return False
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise DamagedEntry(path, "not a groundplan cache entry")
    if header.get("key") != key:
        raise DamagedEntry(path, "it holds another key's entry")
    return True


def _read_npz(path: Path, read: Callable[[np.lib.npyio.NpzFile], T]) -> T | None:
    """What ``read`` takes from the npz archive at ``path`` (no pickles), None when there is no
    file; DamagedEntry when it is no npz archive or ``read`` fails on it."""
    try:
        stored = np.load(path, allow_pickle=False)
        if not isinstance(stored, np.lib.npyio.NpzFile):
            raise DamagedEntry(path, "not an npz archive")
        with stored:
            return read(stored)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
        if isinstance(error, DamagedEntry):
            raise
        raise DamagedEntry(path, f"unreadable: {type(error).__name__}") from None


def write_arrays(path: Path, key: str, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` (no object arrays) as the ``.npz`` entry for ``key``, atomically.

    Raises OSError when the folder cannot be written (the caller says so and goes on).
    """
    header = json.dumps({"format": FORMAT, "key": key, "sha256": _array_digest(arrays)})
    with atomic_output(Path(path)) as temporary, open(temporary, "wb") as stream:
        np.savez(stream, **{_HEADER: np.array(header)}, **arrays)


def _document_digest(content: object) -> str:
    # Python's JSON writes each float so that it reads back exactly: the text is canonical.
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def read_document(path: Path, key: str) -> object | None:
    """The JSON content of the entry at ``path`` for ``key``, or None when there is none.

    Raises
    ------
    DamagedEntry
        When the file is not JSON (truncated, random bytes, empty), not an entry, another key's,
        or its content does not match its digest.
    """
    path = Path(path)
    try:
        document = json.loads(path.read_bytes())
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, ValueError) as error:
        raise DamagedEntry(path, f"unreadable: {type(error).__name__}") from None
    if not isinstance(document, dict) or "content" not in document:
        raise DamagedEntry(path, "not a groundplan cache entry")
    _check(path, {k: v for k, v in document.items() if k != "content"}, key,
           _document_digest(document["content"]))
    return document["content"]


def write_document(path: Path, key: str, content: object) -> None:
    """Write ``content`` (JSON data) as the entry for ``key``, atomically.

    Raises OSError when the folder cannot be written (the caller says so and goes on).
    """
    write_atomic(Path(path), json.dumps({"format": FORMAT, "key": key,
                                         "sha256": _document_digest(content),
                                         "content": content}).encode())


# The folders this process has already said it cannot write in: said once, not at every entry.
_TOLD: set[Path] = set()


def unwritable_note(path: Path, error: OSError, *, once: bool = True) -> str | None:
    """The line a command says when it computed an entry it could not keep: None when this
    process has said it of that folder already, unless ``once`` is False (a note kept on what
    it describes, such as a scene's, is not one a command prints as it goes)."""
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if once and folder in _TOLD:
        return None
    if once:
        _TOLD.add(folder)
    return f"cache: cannot write in {folder} ({error.strerror or error}): computed, not kept"
