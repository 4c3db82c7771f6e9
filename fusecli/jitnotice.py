"""Say once when numba starts compiling (the first run after installing), so a long pause is
explained: kernels are cached on disk afterwards and later runs start in about a second."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

NOTICE = ("compiling the numerical kernels (first run after installing or upgrading, up to "
          "about a minute; cached on disk for later runs)")


@contextlib.contextmanager
def compile_notice(say: Callable[[str], None]) -> Iterator[None]:
    """Within the block, the first numba compilation prints ``NOTICE`` through ``say``."""
    from numba.core import event

    said = False

    class _Once(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            nonlocal said
            if not said:
                said = True
                say(NOTICE)

        def on_end(self, ev: event.Event) -> None:
            pass

    listener = _Once()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
