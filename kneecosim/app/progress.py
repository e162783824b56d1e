"""Progress bars of the app layer (tqdm.auto: a widget in a notebook, text in a terminal)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def build_progress(total: int, enabled: bool = True) -> Iterator[Callable[[str], None]]:
    """A bar over ``total`` FMU builds; yields ``step(name)``, called before each build.

    Disabled (or with stderr not a terminal and no notebook) it shows nothing.
    """
    if not enabled or total < 1:
        yield lambda name: None
        return
    from tqdm.auto import tqdm

    bar = tqdm(total=total, unit="FMU", desc="build", leave=True, file=sys.stderr)
    started = [False]

    def step(name: str) -> None:
        if started[0]:
            bar.update(1)
        started[0] = True
        bar.set_postfix_str(name)

    try:
        yield step
        if started[0]:
            bar.update(1)
    finally:
        bar.close()
