"""Progress on stderr for commands that run longer than a couple of seconds.

On a terminal a tqdm bar; otherwise (a log file, a pipe, a batch job) a plain
line every ``EVERY_S`` seconds (from a thread: also while one long step runs) and
one at the end, so a log shows that the command is alive, how far it got and
when it should end (a command done within ``EVERY_S`` writes nothing).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

EVERY_S = 5.0


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60} min {seconds % 60:02d} s" if seconds >= 60 else f"{seconds} s"


class Bar:
    """One progress bar: ``update(n)``, ``set(done, total, note)``; a context manager.

    Off a terminal a line ``desc: done/total unit(s), elapsed, ETA, note, running`` is
    printed every ``EVERY_S`` seconds from a daemon thread, also while one step takes long
    (a step is never silent until it ends), and ``..., done`` at the end.
    """

    def __init__(self, desc: str, total: int, unit: str = "step", enabled: bool = True,
                 stream: Any = None) -> None:
        self.desc, self.total, self.unit, self.done = desc, int(total), unit, 0
        self.note = ""
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self._tqdm = None
        self._printed = False
        self._start = self._last = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if not enabled:
            return
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._tqdm = tqdm(total=self.total, desc=f"{desc:<12}", unit=unit, file=self.stream,
                              leave=True, dynamic_ncols=True)
        else:
            self._thread = threading.Thread(target=self._beat, daemon=True)
            self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(min(EVERY_S, 0.5)):
            if time.monotonic() - self._last >= EVERY_S:
                self._line("running")

    def _line(self, what: str) -> None:
        with self._lock:
            self._printed = True
            self._last = now = time.monotonic()
            elapsed = now - self._start
            parts = [f"{self.desc}: {self.done}/{self.total} {self.unit}(s)", _duration(elapsed)]
            if what == "running" and 0 < self.done < self.total:
                parts.append(f"ETA {_duration(elapsed / self.done * (self.total - self.done))}")
            if self.note:
                parts.append(self.note)
            print(", ".join([*parts, what]), file=self.stream, flush=True)

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        self.set(self.done + n)

    def set(self, done: int, total: int | None = None, note: str | None = None) -> None:
        """Set the units done (and the total, if it changed; and the note shown with them)."""
        if total is not None and total != self.total:
            self.total = int(total)
            if self._tqdm is not None:
                self._tqdm.total = self.total
        if note is not None:
            self.note = note
            if self._tqdm is not None:
                self._tqdm.set_postfix_str(note, refresh=False)
        step = done - self.done
        self.done = done
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.update(step)
        elif time.monotonic() - self._last >= EVERY_S:
            self._line("running")

    def echo(self, text: str) -> None:
        """Print one line of its own (a decision, a warning) while the bar runs."""
        if self._tqdm is not None:
            self._tqdm.write(text, file=self.stream)
        else:
            with self._lock:
                print(text, file=self.stream, flush=True)

    def close(self, finished: bool = True) -> None:
        """End the bar (a final line when not on a terminal, only when the work finished)."""
        if not self.enabled:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._tqdm is not None:
            self._tqdm.close()
        elif finished and (self._printed or time.monotonic() - self._start >= EVERY_S):
            self._line("done")
        self.enabled = False

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(finished=exc_type is None)  # an error or Ctrl-C says what happened itself


class Reporter:
    """A factory of bars, for code that opens one bar per step (the campaign runner)."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled

    def bar(self, desc: str, total: int, unit: str = "run") -> Bar:
        """Return a new bar for one step."""
        return Bar(desc, total, unit, self.enabled)



class Activity:
    """Progress of one long call that has no steps to count: a line every ``EVERY_S`` seconds.

    ``with Activity("ingest", "reading run.tsv"):`` prints ``ingest: 5 s, reading
    run.tsv`` every few seconds on stderr (on a terminal too) while the call runs,
    and ``ingest: 12 s, done`` at the end if it printed anything; a call done
    within ``EVERY_S`` prints nothing.  The lines come from a daemon thread: the
    call itself is untouched.
    """

    def __init__(self, desc: str, what: str = "working", stream: Any = None, enabled: bool = True) -> None:
        self.desc, self.what, self.enabled = desc, what, enabled
        self.stream = stream or sys.stderr
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)
        self._printed = False
        self._start = time.monotonic()

    def _line(self, what: str) -> None:
        self._printed = True
        print(f"{self.desc}: {time.monotonic() - self._start:.0f} s, {what}", file=self.stream, flush=True)

    def _beat(self) -> None:
        while not self._stop.wait(EVERY_S):
            self._line(self.what)

    def __enter__(self) -> Activity:
        self._start = time.monotonic()
        if self.enabled:
            self._thread.start()
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if not self.enabled:
            return
        self._stop.set()
        self._thread.join()
        if exc_type is None and self._printed:
            self._line("done")
