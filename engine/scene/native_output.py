"""What native libraries print: captured without touching the process's standard output.

spark-dsg's C++ code prints its warnings on C's ``stdout`` stream. This module owns taking those
lines away from the terminal (a face may be drawing on it from another thread) and handing them
to the caller. It knows nothing of scene graphs.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["native_output"]

_CAPTURE = threading.Lock()


def _c_stdout() -> tuple[ctypes.CDLL, ctypes.c_void_p, ctypes._Pointer] | None:
    """The C library, its ``stdout`` stream and that stream's descriptor field, when found.

    spark-dsg's C++ code prints through C's ``stdout`` stream (std::cout is synchronised with
    it), while Python's ``sys.stdout`` and the faces write to file descriptor 1 directly. Pointing
    the stream's own descriptor field elsewhere captures the C++ notes and leaves descriptor 1,
    and every other thread writing to it, alone. The field's place is glibc's ``struct
    _IO_FILE`` layout on 64-bit systems; it is used only when ``fileno(stdout)`` confirms it.
    """
    try:
        libc = ctypes.CDLL(None)
        libc.fileno.argtypes = [ctypes.c_void_p]
        libc.fflush.argtypes = [ctypes.c_void_p]
        address = ctypes.c_void_p.in_dll(libc, "stdout").value
        if not address or ctypes.sizeof(ctypes.c_void_p) != 8:
            return None
        stream = ctypes.c_void_p(address)
        field = ctypes.cast(address + 112, ctypes.POINTER(ctypes.c_int))
        if libc.fileno(stream) != 1 or field[0] != 1:
            return None
        return libc, stream, field
    except (OSError, ValueError, AttributeError):
        return None


@contextlib.contextmanager
def native_output() -> Iterator[list[str]]:
    """Collect what native code (spark-dsg's C++) writes to stdout, one stripped line each.

    Where the C library's stream can be redirected on its own (glibc), descriptor 1 is never
    touched, so a face drawing on the terminal from another thread loses nothing. Elsewhere the
    fallback points descriptor 1 at the capture for the duration, under a lock.
    """
    lines: list[str] = []
    with _CAPTURE, tempfile.TemporaryFile(mode="w+b") as sink:
        c_stdout = _c_stdout()
        if c_stdout is not None:
            libc, stream, field = c_stdout
            libc.fflush(stream)
            field[0] = sink.fileno()
            try:
                yield lines
            finally:
                libc.fflush(stream)
                field[0] = 1
        else:
            sys.stdout.flush()
            try:
                saved = os.dup(1)
            except OSError:  # no file descriptor 1 (some embedded consoles): nothing to capture
                yield lines
                return
            os.dup2(sink.fileno(), 1)
            try:
                yield lines
            finally:
                os.dup2(saved, 1)
                os.close(saved)
        sink.seek(0)
        lines.extend(line.strip() for line in sink.read().decode(errors="replace").splitlines()
                     if line.strip())
