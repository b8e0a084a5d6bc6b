"""What graspopt shows while it works: each phase logged with its time, a status line on a terminal.

* :func:`phase` wraps a piece of long work (a mesh's load, stage 1's starts, a
  stage-2 candidate, the coupled fallback, a decomposition): it logs the phase
  at INFO when it begins and again with its time when it ends (``graspopt -v``).
* The **status line**: with :func:`set_progress` on (the command line turns it on
  at the default verbosity when stderr is a terminal, never with ``-q`` or
  ``-v``), work that lasts longer than :data:`DELAY_S` shows one line on stderr
  (tqdm) naming the phase under way and its count of :func:`step` s, cleared when
  the work ends. Library code never turns it on by itself.
* :func:`captured` takes what C and C++ libraries write to the process's stdout and
  stderr file descriptors (CoACD's log, solver banners) while inside, and logs it at
  DEBUG instead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar, TextIO

__all__ = [
    "DELAY_S",
    "REFRESH_S",
    "Phase",
    "captured",
    "phase",
    "progress_on",
    "set_progress",
    "step",
    "wants_progress",
]

#: work shorter than this shows no status line [s]
DELAY_S = 2.0
#: the status line is redrawn at most this often [s]
REFRESH_S = 0.1


@dataclass
class Phase:
    """One phase under way.

    Attributes:
        what: what it does (``"stage 1: 8 IPOPT starts"``).
        total: the steps it will take, when known.
        unit: what a step is (``"IPOPT starts"``), for the status line (no unit: steps not counted).
        short: its name on the status line (default ``what``).
        done: the steps taken (:func:`step`).
        outcome: a few words its end line adds (``"success"``), set by the work.
        t0: when it began (``time.perf_counter``) [s].
    """

    what: str
    total: int | None = None
    unit: str = ""
    short: str = ""
    done: int = 0
    outcome: str = ""
    t0: float = field(default_factory=time.perf_counter)

    def label(self) -> str:
        """The phase and its count, as the status line shows it."""
        name = self.short or self.what
        if not self.unit:
            return name
        count = f"{self.done}/{self.total}" if self.total else str(self.done)
        return f"{name} ({count} {self.unit})"


class _Line:
    """The status line: the phases under way (outermost first) and, once shown, its tqdm bar."""

    on: ClassVar[bool] = False
    stack: ClassVar[list[Phase]] = []  # one status line per process
    bar: ClassVar[Any] = None
    drawn: ClassVar[float] = 0.0


def set_progress(on: bool) -> None:
    """Turn the status line on or off (the command line's choice; off by default)."""
    _Line.on = bool(on)


def progress_on() -> bool:
    """Whether the status line is on."""
    return _Line.on


def wants_progress(quiet: bool, verbose: int, stream: TextIO | None = None) -> bool:
    """The command line's rule: a status line at the default verbosity, on a terminal only.

    Args:
        quiet: ``-q`` given (nothing is printed).
        verbose: the count of ``-v`` (the log speaks instead).
        stream: where the line goes (default ``sys.stderr``).
    """
    stream = sys.stderr if stream is None else stream
    try:
        tty = bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # closed or not a file
        tty = False
    return tty and not quiet and verbose == 0


def _show() -> None:
    """Draw the status line (created once the outermost phase has lasted DELAY_S)."""
    if not _Line.on or not _Line.stack:
        return
    now = time.perf_counter()
    if now - _Line.stack[0].t0 < DELAY_S or (_Line.bar is not None and now - _Line.drawn < REFRESH_S):
        return
    _Line.drawn = now
    columns, rows = _terminal_size()
    width = max(20, columns - 22)
    text = " > ".join(p.label() for p in _Line.stack[-2:])  # the phase under way and the one it is part of
    text = text if len(text) <= width else "..." + text[-width + 3 :]
    if _Line.bar is None:
        from tqdm import tqdm

        line = "graspopt: {desc} [{elapsed}]"
        _Line.bar = tqdm(desc=text, file=sys.stderr, leave=False, ncols=columns, nrows=rows, bar_format=line)
    else:
        _Line.bar.set_description_str(text, refresh=True)


def _terminal_size() -> tuple[int, int]:
    """Stderr's terminal size; (80, 24) where it says 0 x 0 (a bare pseudo-terminal: tqdm would draw nothing)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (AttributeError, ValueError, OSError):
        size = shutil.get_terminal_size((80, 24))
    return size.columns or 80, size.lines or 24


def _close() -> None:
    if _Line.bar is not None:
        _Line.bar.close()
        _Line.bar = None


def step(n: int = 1) -> None:
    """``n`` steps of the innermost phase that counts them done (an IPOPT start): the status line moves."""
    counting = [p for p in _Line.stack if p.unit]
    if counting:
        counting[-1].done += n
    _show()


@contextlib.contextmanager
def phase(
    logger: logging.Logger, what: str, total: int | None = None, unit: str = "", short: str = ""
) -> Iterator[Phase]:
    """A phase of long work: logged at INFO when it begins and with its time when it ends.

    Args:
        logger: the module's logger.
        what: what the phase does, a few words.
        total: the steps it will take (:func:`step`), when known.
        unit: what a step is, for the status line (``"IPOPT starts"``; none: the phase counts no steps).
        short: its name on the status line (default ``what``).

    Yields:
        The :class:`Phase`; its ``outcome`` is added to the end line.
    """
    ph = Phase(what, total, unit, short)
    logger.info("%s", what)
    _Line.stack.append(ph)
    _show()
    ended = "stopped"
    try:
        yield ph
        ended = ph.outcome
    finally:
        _Line.stack.remove(ph)
        if not _Line.stack:
            _close()
        else:
            _show()
        took = time.perf_counter() - ph.t0
        logger.info("%s: %s%.2f s", what, f"{ended}, " if ended else "", took)


@contextlib.contextmanager
def captured(logger: logging.Logger, what: str = "") -> Iterator[None]:
    """Output written to the stdout and stderr file descriptors inside, logged at DEBUG instead of shown.

    C and C++ libraries (CoACD, solver banners) write there past Python's
    ``sys.stdout``; Python's own streams are flushed into the capture too. The
    log's own handlers keep writing where they did (a warning logged inside is
    still shown, at the log's level). Where the descriptors cannot be duplicated,
    nothing is captured.

    Args:
        logger: the logger that gets the captured lines (DEBUG).
        what: a prefix for those lines (``"coacd"``).
    """
    _flush()
    try:
        sink = tempfile.TemporaryFile()
        saved = [os.dup(1), os.dup(2)]
    except OSError:
        yield
        return
    swapped = _log_to(saved)
    try:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        yield
    finally:
        _flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for handler, old, stream in swapped:
            handler.setStream(old)
            stream.close()
        for fd in saved:
            os.close(fd)
        sink.seek(0)
        text = sink.read().decode("utf-8", errors="replace")
        sink.close()
        prefix = f"{what}: " if what else ""
        for line in text.splitlines():
            if line.strip():
                logger.debug("%s%s", prefix, line.rstrip())


def _flush() -> None:
    for s in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            s.flush()


def _log_to(saved: list[int]) -> list[tuple[logging.StreamHandler[Any], Any, TextIO]]:
    """The root log's handlers that write to fd 1 or 2, pointed at the saved copies of those descriptors."""
    swapped: list[tuple[logging.StreamHandler[Any], Any, TextIO]] = []
    for handler in logging.getLogger().handlers:
        if not isinstance(handler, logging.StreamHandler):
            continue
        try:
            fd = handler.stream.fileno()
        except (AttributeError, ValueError, OSError):  # a StringIO (pytest's capture), a closed stream
            continue
        if fd in (1, 2):
            stream = os.fdopen(os.dup(saved[fd - 1]), "w", buffering=1, encoding="utf-8", errors="replace")
            swapped.append((handler, handler.setStream(stream), stream))
    return swapped
