"""Progress bars that suit where a person watches: the one place bars are created.

:func:`progress_bar` returns a tqdm-like object whose kind depends on where the output
goes (:func:`progress_mode`):

``"widget"``
    In a Jupyter kernel with ``ipywidgets`` installed: tqdm's notebook widget.
``"off"``
    In a Jupyter kernel without ``ipywidgets``: no bar at all (tqdm's text fallback
    would print carriage-return updates into the saved cell outputs, and
    ``tqdm.auto`` warns ``IProgress not found``).
``"bar"``
    ``sys.stderr`` is a terminal: tqdm's text bar.
``"final"``
    ``sys.stderr`` is redirected to a file or a pipe: nothing while it runs, one line
    (tqdm's summary: count, elapsed time, rate, postfix) when the bar closes, so a log
    holds one line per bar instead of thousands of updates; a bar closed before any
    update writes nothing.

The environment variable ``AHV_ANALYSIS_PROGRESS`` (one of the four names) overrides
the detection, e.g. ``AHV_ANALYSIS_PROGRESS=off`` in a batch job; :func:`silenced`
turns every bar off inside a ``with`` block (a command's ``--no-progress``).

:func:`progress_steps` is the line of one long task made of named steps (compiling a
closed loop, :mod:`ahv_analysis.simulation.fast`): on a terminal a bar naming the
current step whose elapsed time ticks every second; redirected, one line when the task
starts and one when it ends, so a log says at once what the process is doing.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from typing import IO, Any

__all__ = ["progress_bar", "progress_mode", "progress_steps", "progress_write", "silenced",
           "MODES",
           "FinalLineBar", "Steps"]

MODES = ("widget", "off", "bar", "final")
_ENV = "AHV_ANALYSIS_PROGRESS"
# False inside silenced(): every bar is disabled.
_ENABLED: contextvars.ContextVar[bool] = contextvars.ContextVar("ahv_progress", default=True)


@contextlib.contextmanager
def silenced(flag: bool = True) -> Iterator[None]:
    """Inside the block, :func:`progress_bar` and :func:`progress_steps` show nothing.

    ``silenced(False)`` changes nothing (``with silenced(args.no_progress):``).
    """
    token = _ENABLED.set(_ENABLED.get() and not flag)
    try:
        yield
    finally:
        _ENABLED.reset(token)


def progress_mode(stream: IO[str] | None = None) -> str:
    """Which kind of bar suits the current output (one of :data:`MODES`).

    Parameters
    ----------
    stream : text stream, optional
        Where the bar writes (default ``sys.stderr``).

    Raises
    ------
    ValueError
        ``AHV_ANALYSIS_PROGRESS`` is set to something other than a mode.
    """
    forced = os.environ.get(_ENV)
    if forced:
        if forced not in MODES:
            raise ValueError(f"{_ENV}={forced!r}: expected one of {', '.join(MODES)}")
        return forced
    if _in_jupyter():
        return "widget" if _has_ipywidgets() else "off"
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return "bar" if isatty is not None and isatty() else "final"


def progress_bar(iterable: Iterable[Any] | None = None, *, enabled: bool = True,
                 mode: str | None = None, **kwargs: Any) -> Any:
    """A progress bar for ``iterable`` (or for manual ``update`` calls).

    Parameters
    ----------
    iterable : iterable, optional
        Wrapped and iterated as with ``tqdm(iterable)``.
    enabled : bool, optional
        ``False`` gives a disabled bar whatever the mode.
    mode : str, optional
        One of :data:`MODES`; detected by :func:`progress_mode` by default.
    **kwargs
        tqdm's keyword arguments (``total``, ``desc``, ``unit``, ``leave``, ...).

    Returns
    -------
    tqdm.tqdm or FinalLineBar
        Supports ``update``, ``set_postfix_str``, ``close``, iteration and ``with``.
    """
    if kwargs.pop("disable", False) or not _ENABLED.get():
        enabled = False
    file = kwargs.get("file")
    mode = progress_mode(file) if mode is None else mode
    if mode not in MODES:
        raise ValueError(f"mode={mode!r}: expected one of {', '.join(MODES)}")
    if not enabled or mode == "off":
        from tqdm.std import tqdm

        return tqdm(iterable, disable=True, **kwargs)
    if mode == "widget":
        from tqdm.notebook import tqdm as notebook_tqdm

        return notebook_tqdm(iterable, **kwargs)
    if mode == "bar":
        from tqdm.std import tqdm

        return tqdm(iterable, **kwargs)
    return FinalLineBar(iterable, **kwargs)


class FinalLineBar:
    """A bar that stays silent while it runs and writes one summary line on close.

    It accepts tqdm's keyword arguments (those it does not use are ignored, so callers
    pass the same ones in every mode) and tqdm's summary format.
    """

    def __init__(self, iterable: Iterable[Any] | None = None, *, total: float | None = None,
                 desc: str | None = None, unit: str = "it", initial: float = 0,
                 file: IO[str] | None = None, **_ignored: Any) -> None:
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)     # type: ignore[arg-type]
        self.total = total
        self.desc = desc or ""
        self.unit = unit
        self.n: float = initial
        self.initial = initial
        self.postfix = ""
        self.file = file
        self.start = time.monotonic()
        self.closed = False
        self.updated = False

    def update(self, n: float = 1) -> None:
        self.n += n
        self.updated = True

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = s

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        self.desc = desc or ""

    def refresh(self) -> None:
        """Nothing to redraw: the line is written once, on close."""

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if not self.updated:
            return          # a bar replaced before it started says nothing useful
        from tqdm.std import tqdm

        line = tqdm.format_meter(self.n, self.total, time.monotonic() - self.start,
                                 ncols=0, prefix=self.desc, unit=self.unit,
                                 postfix=self.postfix or None, initial=self.initial)
        stream = sys.stderr if self.file is None else self.file
        print(line, file=stream, flush=True)

    def __iter__(self) -> Iterator[Any]:
        if self.iterable is None:
            raise TypeError("FinalLineBar: nothing to iterate (no iterable given)")
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> FinalLineBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_write(line: str, *, file: IO[str] | None = None) -> None:
    """One line beside the bars (tqdm's ``write``: a live bar is redrawn below it).

    Nothing in mode ``"off"`` or inside :func:`silenced`.
    """
    if not _ENABLED.get():
        return
    mode = progress_mode(file)
    if mode == "off":
        return
    from tqdm.std import tqdm

    tqdm.write(line, file=sys.stderr if file is None else file)


class Steps:
    """The handle of :func:`progress_steps`: :meth:`step` names the step that starts."""

    def __init__(self, desc: str, total: int, mode: str, file: IO[str] | None) -> None:
        self.desc = desc
        self.mode = mode
        self.file = file
        self.start = time.monotonic()
        self.current = ""
        self.done = 0
        self.summary = ""
        self._bar: Any = None
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None
        if mode in ("bar", "widget"):
            # the step's name and the time so far (the number of steps a task takes
            # is not always known when it starts)
            self._bar = progress_bar(total=total, desc=desc, mode=mode, file=file,
                                     leave=True, bar_format="{desc}: [{elapsed}]{postfix}")
            self._ticker = threading.Thread(target=self._tick, daemon=True,
                                            name="ahv-progress-steps")
            self._ticker.start()
        elif mode == "final":
            self._print(f"{desc} ...")

    def _print(self, line: str) -> None:
        print(line, file=sys.stderr if self.file is None else self.file, flush=True)

    def _tick(self) -> None:
        while not self._stop.wait(1.0):
            try:
                self._bar.refresh()
            except Exception:   # the stream went away: stop ticking
                return

    def step(self, name: str) -> None:
        """Mark the previous step done and ``name`` as the one running."""
        if self.current and self._bar is not None:
            self._bar.update(1)
        if self.current:
            self.done += 1
        self.current = name
        if self._bar is not None:
            self._bar.set_postfix_str(name)

    def describe(self, desc: str) -> None:
        """Change the task's description (a name known once the task has begun)."""
        self.desc = desc
        if self._bar is not None:
            self._bar.set_description_str(desc)

    def close(self, summary: str = "", *, failed: bool = False) -> None:
        """End the line: ``summary`` (what was done, how long) closes it."""
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=2.0)
        elapsed = time.monotonic() - self.start
        if self._bar is not None:
            if self.current and not failed:
                self._bar.update(1)
            self._bar.set_postfix_str("stopped" if failed else (summary or "done"))
            self._bar.close()
        elif self.mode == "final":
            self._print(f"{self.desc}: stopped after {elapsed:.1f} s" if failed else
                        f"{self.desc}: {summary or 'done'} ({elapsed:.1f} s)")


@contextlib.contextmanager
def progress_steps(desc: str, steps: Sequence[str] | int, *, enabled: bool = True,
                   mode: str | None = None, file: IO[str] | None = None) -> Iterator[Steps]:
    """The line of a long task made of steps (see the module docstring).

    Parameters
    ----------
    desc : str
        What the task does, e.g. ``"compiling the closed loop ... once"``.
    steps : sequence of str or int
        The steps (or their number); :meth:`Steps.step` names each as it starts.
    enabled : bool, optional
        ``False`` shows nothing.
    mode : str, optional
        One of :data:`MODES` (default: :func:`progress_mode`).
    file : text stream, optional
        Where the line goes (default ``sys.stderr``).

    Yields
    ------
    Steps
        Its ``summary`` attribute, set inside the block, ends the line.
    """
    total = steps if isinstance(steps, int) else len(steps)
    mode = progress_mode(file) if mode is None else mode
    if mode not in MODES:
        raise ValueError(f"mode={mode!r}: expected one of {', '.join(MODES)}")
    if not enabled or not _ENABLED.get():
        mode = "off"
    handle = Steps(desc, total, mode, file)
    try:
        yield handle
    except BaseException:
        handle.close(failed=True)
        raise
    handle.close(handle.summary)


def _in_jupyter() -> bool:
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    try:
        ip = shell.get_ipython()
    except AttributeError:
        return False
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def _has_ipywidgets() -> bool:
    try:
        import ipywidgets  # noqa: F401
    except ImportError:
        return False
    return True
