"""Long work on a terminal: the engine's progress records as one status line, rewritten in place.

Owns the listening to the ``groundplan.progress`` logger (on which engine.mission says each stage
as it starts and the cover counts its regions) and the drawing of that line. It draws nothing on
a stream that is not a terminal, so that pipes, files and tests read only the results. No
reasoning happens here, and the line is never part of a command's output.
"""

from __future__ import annotations

import logging
import shutil
import threading
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["PROGRESS_LOGGER", "ProgressLine"]

PROGRESS_LOGGER = "groundplan.progress"


class _Relay(logging.Handler):
    def __init__(self, line: ProgressLine) -> None:
        super().__init__(logging.INFO)
        self.line = line

    def emit(self, record: logging.LogRecord) -> None:
        self.line.report(record.getMessage())


class ProgressLine:
    """``LABEL: what the engine is doing (N s)`` on ``stream`` while the ``with`` block runs
    (``working`` until the engine says what).

    The line appears with the first progress record or after ``delay`` seconds, whichever is
    first (a quick command draws nothing), is kept to the terminal's width, shows the seconds
    so far (refreshed every ``tick``), and is erased when the block ends, or for good once
    ``stop`` is called (a face that draws its own progress from then on, as the command line's
    execution bar does). ``terminal`` overrides ``stream.isatty()``.
    """

    def __init__(self, stream: TextIO, label: str, *, terminal: bool | None = None,
                 delay: float = 1.0, tick: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream, self.label = stream, label
        if terminal is None:
            terminal = bool(getattr(stream, "isatty", lambda: False)())
        self.terminal = terminal
        self.delay, self.tick, self.clock = delay, tick, clock
        self.status = ""
        self.shown = False          # the line is on the screen now
        self.stopped = False
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._ticker: threading.Thread | None = None
        self._relay = _Relay(self)
        self._level = logging.NOTSET
        self._started = 0.0

    def __enter__(self) -> ProgressLine:
        if not self.terminal:
            return self
        self._started = self.clock()
        logger = logging.getLogger(PROGRESS_LOGGER)
        self._level = logger.level
        logger.setLevel(logging.INFO)
        logger.addHandler(self._relay)
        self._ticker = threading.Thread(target=self._tick, name="progress-line", daemon=True)
        self._ticker.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.terminal:
            return
        logger = logging.getLogger(PROGRESS_LOGGER)
        logger.removeHandler(self._relay)
        logger.setLevel(self._level)
        self._done.set()
        if self._ticker is not None:
            self._ticker.join()
        self.stop()

    def report(self, status: str) -> None:
        """What the work is doing now (a progress record's message)."""
        with self._lock:
            self.status = status
            self._draw()

    def stop(self) -> None:
        """Erase the line and draw it no more."""
        with self._lock:
            self.stopped = True
            if self.shown:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
                self.shown = False

    def text(self) -> str:
        """The line as it would be drawn now."""
        seconds = self.clock() - self._started
        return f"{self.label}: {self.status or 'working'} ({seconds:.0f} s)"

    def _tick(self) -> None:
        first = True
        while not self._done.wait(self.delay if first else self.tick):
            first = False
            with self._lock:
                self._draw()

    def _draw(self) -> None:   # under the lock
        if self.stopped:
            return
        width = max(shutil.get_terminal_size((80, 24)).columns - 1, 10)
        self.stream.write("\r\x1b[K" + self.text()[:width])
        self.stream.flush()
        self.shown = True
