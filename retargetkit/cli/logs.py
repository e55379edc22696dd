"""The command line's one logging setup: one terminal line per record, tracebacks in a log file.

:func:`start` (from ``main``; ``-q`` errors only, default warnings, ``-v`` info, ``-vv`` debug)
sends every record through a queue to a listener thread, so that a real-time loop never waits on
the terminal or the disk. The terminal gets one line per record, never a traceback; the log file
(:func:`use_file`: ``<output folder>/retargetkit.log``, or ``--log FILE``) gets every record at
info level and up (debug with ``-vv``), tracebacks included, and what was logged before it was
opened. A run that logged a traceback without a log file, or that crashed, writes its log to a
temporary file and says where in one line.
"""

from __future__ import annotations

import copy
import logging
import logging.handlers
import os
import queue
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

LOG_NAME = "retargetkit.log"
FILE_FORMAT = "%(asctime)s %(levelname)-7s %(name)s [%(threadName)s] %(message)s"
#: ``extra=TERMINAL_OFF`` keeps a record out of the terminal (a line the CLI prints itself)
TERMINAL_OFF = {"terminal": False}


def _level_for(verbose: int, quiet: bool) -> int:
    if quiet:
        return logging.ERROR
    return {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)


class _Prepared(logging.handlers.QueueHandler):
    """Queues a copy of the record with its message and traceback rendered (the traceback kept apart)."""

    def prepare(self, record: logging.LogRecord) -> logging.LogRecord:
        r = copy.copy(record)
        r.msg, r.args = record.getMessage(), None
        if record.exc_info:
            r.exc_text = logging.Formatter().formatException(record.exc_info)
        r.exc_info = None
        return r


class _Terminal(logging.Handler):
    """One line per record on the current ``sys.stderr``: ``live.teleop: error: ...``."""

    def __init__(self, level: int, session: "LogSession"):
        super().__init__(level)
        self.session = session
        self.addFilter(lambda r: getattr(r, "terminal", True))

    def format(self, record: logging.LogRecord) -> str:
        name = record.name.removeprefix("retargetkit.")
        first = (record.getMessage().strip().splitlines() or [""])[0]
        text = f"{name}: {record.levelname.lower()}: {first}" if record.levelno >= logging.WARNING else f"{name}: {first}"
        if record.exc_text:
            where = self.session.path
            text += f" (traceback in {where})" if where is not None else " (traceback in the log)"
        return text

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:  # the terminal went away: the record is still in the log file
            self.handleError(record)


class _FileSlot(logging.Handler):
    """The log file once it is known; until then the records wait in memory (the last 10,000)."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.file: logging.FileHandler | None = None
        self.buffer: deque[logging.LogRecord] = deque(maxlen=10_000)
        self.tracebacks = 0

    def emit(self, record: logging.LogRecord) -> None:  # the handler's lock is held
        if record.exc_text:
            self.tracebacks += 1
        if self.file is not None:
            self.file.emit(record)
        else:
            self.buffer.append(record)

    def open(self, path: Path) -> None:
        with self.lock:
            if self.file is not None:
                return
            path.parent.mkdir(parents=True, exist_ok=True)
            fh = logging.FileHandler(path, "a", encoding="utf-8")
            fh.setFormatter(logging.Formatter(FILE_FORMAT))
            for r in self.buffer:
                fh.emit(r)
            self.buffer.clear()
            self.file = fh

    def close(self) -> None:
        with self.lock:
            if self.file is not None:
                self.file.close()
        super().close()


class LogSession:
    """The logging of one command-line run: set up by :func:`start`, ended by :meth:`close`."""

    def __init__(self, verbose: int = 0, quiet: bool = False, command: str = ""):
        self.path: Path | None = None
        self._closed = False
        self._lock = threading.Lock()
        self._slot = _FileSlot()
        self._terminal = _Terminal(_level_for(verbose, quiet), self)
        self._queue: queue.SimpleQueue[logging.LogRecord] = queue.SimpleQueue()
        self._handler = _Prepared(self._queue)
        self._listener = logging.handlers.QueueListener(self._queue, self._terminal, self._slot,
                                                        respect_handler_level=True)
        root = logging.getLogger()
        self._root_level = root.level
        root.addHandler(self._handler)
        self.set_levels(verbose, quiet)
        self._listener.start()
        logging.getLogger("retargetkit.cli").info("retargetkit %s (pid %d)", command, os.getpid(), extra=TERMINAL_OFF)

    def set_levels(self, verbose: int = 0, quiet: bool = False) -> None:
        """The terminal's level (``-q``, ``-v``, ``-vv``) and the log file's (info; debug with ``-vv``)."""
        self._terminal.setLevel(_level_for(verbose, quiet))
        logging.getLogger().setLevel(logging.DEBUG if verbose >= 2 else logging.INFO)

    def use_file(self, path: str | os.PathLike) -> Path:
        """Log to ``path`` (appending) from now on, with what was logged so far; the first call wins."""
        with self._lock:
            if self.path is None:
                p = Path(path).expanduser()
                self._slot.open(p)
                self.path = p
            return self.path

    def crashed(self, error: BaseException) -> Path:
        """Write ``error`` with its traceback to the log file (straight, whatever the loggers' state; not on
        the terminal) and return where the log is."""
        record = logging.LogRecord("retargetkit.cli", logging.CRITICAL, __file__, 0, "unexpected %s: %s",
                                   (type(error).__name__, error), (type(error), error, error.__traceback__))
        path = self._fallback_file()
        self._slot.handle(self._handler.prepare(record))
        return path

    def _fallback_file(self) -> Path:
        if self.path is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            self.use_file(Path(tempfile.gettempdir()) / f"retargetkit-{stamp}-{os.getpid()}.log")
        assert self.path is not None
        return self.path

    def close(self) -> None:
        """Flush the queue, and end the setup (once); tracebacks logged without a file go to a temporary one
        (its path said in one line)."""
        if self._closed:
            return
        self._closed = True
        if self._listener._thread is not None:
            self._listener.stop()  # every queued record is handled first
        if self.path is None and self._slot.tracebacks:
            print(f"log: tracebacks written to {self._fallback_file()}", file=sys.stderr)
        root = logging.getLogger()
        root.removeHandler(self._handler)
        root.setLevel(self._root_level)
        self._slot.close()


_current: LogSession | None = None


def start(verbose: int = 0, quiet: bool = False, command: str = "") -> LogSession:
    """Set up logging for this command-line run (``command``: its arguments, for the log; ends the
    previous setup, if any)."""
    global _current
    if _current is not None:
        _current.close()
    _current = LogSession(verbose, quiet, command)
    return _current


def use_file(path: str | os.PathLike) -> Path | None:
    """Log to ``path`` from now on (no-op outside a command-line run, e.g. a library call)."""
    return _current.use_file(path) if _current is not None else None


def stop() -> None:
    """End this run's logging setup (flushes the log)."""
    global _current
    if _current is not None:
        _current.close()
        _current = None
