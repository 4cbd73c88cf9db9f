"""Progress of a long job (seeds of ``swarm-gcs offline``, runs of ``swarm-gcs sweep``).

On a terminal: a tqdm bar with the rate and ETA, seeds done and failed, each item's line
printed above it. Anywhere else (a pipe, a file, CI, tests): one plain line per item, the
item's text then ``[done/total, failed, ETA]``.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_eta"]


def format_eta(seconds: float | None) -> str:
    """``1h02m``, ``3m05s``, ``12s``; ``?`` before any rate is known."""
    if seconds is None:
        return "?"
    s = round(seconds)
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    """Counts items as they finish.

    Parameters
    ----------
    total : int
        Items of the whole job, those done before (``done``) included.
    done, failed : int
        Already done before this session (a resumed job), and how many of them failed.
    unit : str
    stream : file, optional
        Default ``sys.stdout``.
    bar : bool, optional
        Default: whether ``stream`` is a terminal.
    """

    def __init__(self, total: int, *, done: int = 0, failed: int = 0, unit: str = "seed", stream=None,
                 bar: bool | None = None) -> None:
        self.stream = sys.stdout if stream is None else stream
        self.total, self.done, self.failed = int(total), int(done), int(failed)
        self._start_done = self.done
        self._t0 = time.monotonic()
        if bar is None:
            isatty = getattr(self.stream, "isatty", None)
            bar = bool(isatty and isatty())
        self._bar = None
        if bar:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit=unit, file=self.stream, dynamic_ncols=True,
                             smoothing=0.05)
            self._bar.set_postfix_str(self._postfix())

    def _postfix(self) -> str:
        return f"{self.failed} failed"

    def eta_s(self) -> float | None:
        """Remaining seconds at this session's rate (None before its first item)."""
        n = self.done - self._start_done
        if n <= 0:
            return None
        return (time.monotonic() - self._t0) / n * max(0, self.total - self.done)

    def item(self, line: str, *, failed: bool = False) -> None:
        """One more item finished, with its line."""
        self.done += 1
        self.failed += bool(failed)
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
            self._bar.set_postfix_str(self._postfix(), refresh=False)
            self._bar.update(1)
        else:
            print(f"{line}  [{self.done}/{self.total}, {self.failed} failed, ETA {format_eta(self.eta_s())}]",
                  file=self.stream, flush=True)

    def note(self, line: str) -> None:
        """A line that is not an item (above the bar on a terminal)."""
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
