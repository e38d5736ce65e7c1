# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Progress bars of the long commands (``run``, ``sweep``, ``compare``, ``tune``).

A bar is drawn with tqdm on stderr, and only when stderr is a terminal: piped, redirected or
captured output gets nothing extra, and work done within ``DELAY_S`` shows no bar at all.
Lines a command prints while its bar is drawn go through ``Progress.print``, which writes
them to stdout above the bar.
"""
from __future__ import annotations

import contextlib
import sys
from typing import Any, Iterator, Optional

DELAY_S = 0.5  # [s]
# The bar's text: counts as whole numbers, whatever the (fractional) amounts advanced.
BAR_FORMAT = ('{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} {unit} '
              '[{elapsed}<{remaining}{postfix}]')


def on_terminal() -> bool:
    """Return whether stderr is a terminal, where the long commands draw their bar."""
    isatty = getattr(sys.stderr, 'isatty', None)
    return bool(isatty is not None and isatty())


class Progress:
    """One command's bar; every method does nothing but ``print`` when no bar is drawn.

    Args:
        bar: the tqdm bar, or None for none.
    """

    def __init__(self, bar: Any = None) -> None:
        self._bar = bar

    @property
    def enabled(self) -> bool:
        """Whether there is a bar (drawn once its work outlasts ``DELAY_S``)."""
        return self._bar is not None

    def advance(self, amount: float) -> None:
        """Count ``amount`` more units of work done (may be fractional)."""
        if self._bar is not None:
            self._bar.update(amount)

    def reach(self, done: float) -> None:
        """Set the work done so far to ``done`` units (a time, for a run)."""
        if self._bar is not None and done > self._bar.n:
            self._bar.update(done - self._bar.n)

    def note(self, text: str) -> None:
        """Show ``text`` after the bar (e.g. the best cost so far)."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def print(self, text: str) -> None:
        """Print one line on stdout, above the bar when one is drawn."""
        if self._bar is None:
            print(text, flush=True)
        else:
            from tqdm import tqdm
            tqdm.write(text, file=sys.stdout)


@contextlib.contextmanager
def progress(total: float, unit: str, description: str,
             enabled: Optional[bool] = None) -> Iterator[Progress]:
    """Draw a progress bar for the block's work, then close it.

    Args:
        total: the work in all, in ``unit``.
        unit: what is counted, e.g. ``variants``, ``trials``, ``sim s``.
        description: the text before the bar, e.g. ``twmr sweep``.
        enabled: draw at all; None: when stderr is a terminal (``on_terminal``).

    Yields:
        The bar's ``Progress``.
    """
    if not (on_terminal() if enabled is None else enabled):
        yield Progress()
        return
    from tqdm import tqdm
    bar = tqdm(total=total, unit=unit, desc=description, file=sys.stderr, mininterval=0.2,
               delay=DELAY_S, dynamic_ncols=True, bar_format=BAR_FORMAT)
    try:
        yield Progress(bar)
    finally:
        bar.close()
