"""Progress of long work on stderr: one bar per running stage while stderr is a terminal.

Library code reports without knowing whether anyone is looking::

    from fusecli import progress

    with progress.task("filtering", total=n_events, unit="sample") as bar:
        for a, b in chunks:
            ...                      # one compiled call per chunk
            bar.update(b - a)

and stays silent (a no-op bar) unless a command switched bars on around it::

    with progress.shown(not quiet):  # bars only when stderr is a terminal, too
        ...

A bar shows its stage, the count (bytes, samples …), the rate and the ETA (tqdm), and vanishes
when its stage ends, so what stays on the terminal are the command's own messages; print those
with ``progress.echo`` while a bar may be up, so the bar is not torn. Work spread over
processes (``fuse batch``) is reported by the parent, e.g. ``task("logs", total=len(logs),
unit="log")`` advanced as each log finishes; the workers report nothing (bars are off in a
process that did not call ``shown``).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

_state = {"on": False}
#: units counted in the millions (shown as 1.2M, 340k); others (file, log) as plain integers
SCALED = ("B", "sample", "event", "row")


def active() -> bool:
    """Whether bars are being shown (inside ``shown(True)`` with stderr a terminal)."""
    return _state["on"]


def stderr_is_terminal() -> bool:
    """Whether stderr is an interactive terminal (a closed or replaced stream is not)."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


@contextlib.contextmanager
def shown(enabled: bool = True) -> Iterator[bool]:
    """Within the block, tasks draw bars if ``enabled`` and stderr is a terminal; yields that."""
    before = _state["on"]
    _state["on"] = bool(enabled) and stderr_is_terminal()
    try:
        yield _state["on"]
    finally:
        _state["on"] = before


class Bar:
    """What a task yields: ``update(n)`` adds done work, ``set(done)`` sets it, ``total``."""

    def __init__(self, impl: Any = None, total: float | None = None,
                 initial: float = 0.0) -> None:
        """A bar drawn by ``impl`` (a tqdm), or a silent one (None), ``initial`` units done."""
        self._impl = impl
        self.total = total
        self.done = float(initial)
        self.postfix = ""

    def update(self, n: float = 1) -> None:
        """Count ``n`` more units of work as done."""
        self.done += n
        if self._impl is not None:
            self._impl.update(n)

    def set(self, done: float) -> None:
        """Set the work done so far (absolute)."""
        self.update(done - self.done)

    def set_postfix(self, text: str) -> None:
        """Show ``text`` after the counts (e.g. ``2 failed``); "" shows nothing."""
        if text == self.postfix:
            return
        self.postfix = text
        if self._impl is not None:
            self._impl.set_postfix_str(text, refresh=True)

    def set_total(self, total: float | None) -> None:
        """Change the total (work found to be larger or smaller than announced)."""
        self.total = total
        if self._impl is not None:
            self._impl.total = total
            self._impl.refresh()


@contextlib.contextmanager
def task(desc: str, total: float | None = None, unit: str = "it",
         initial: float = 0) -> Iterator[Bar]:
    """A stage of work with a bar while bars are shown (``unit="B"``: bytes, by 1024);
    ``initial`` units are done already (counted, but not in the rate and ETA)."""
    if not _state["on"]:
        yield Bar(None, total, initial)
        return
    from tqdm import tqdm

    impl = tqdm(total=total, desc=desc, unit=unit, unit_scale=unit in SCALED,
                unit_divisor=1024 if unit == "B" else 1000, leave=False, file=sys.stderr,
                dynamic_ncols=True, mininterval=0.2, smoothing=0.1, initial=initial)
    try:
        yield Bar(impl, total, initial)
    finally:
        impl.close()


def echo(message: str) -> None:
    """Print a line on stderr; bars that are up are cleared first and drawn again after."""
    if _state["on"]:
        from tqdm import tqdm

        with tqdm.external_write_mode(file=sys.stderr):
            print(message, file=sys.stderr, flush=True)
    else:
        print(message, file=sys.stderr, flush=True)
