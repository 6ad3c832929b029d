"""Loading a command's libraries quickly.

Importing rerun-sdk, numpy, pyarrow or the simulator creates a few hundred thousand
objects that live as long as the process; the cyclic garbage collector's passes over them
while they are being made find nothing to free and cost ~15 % of the import time (0.1 s
of a small `owmm view`). `libraries()` pauses the collector for the imports and then
freezes what they made (`gc.freeze`), so that later collections do not walk it either.
The few thousand objects in cycles the imports leave behind (~7,000 for `owmm view`, well
under a megabyte) are frozen with the rest: collecting them first walks all ~100,000 new
objects, ~35 ms, more than the memory is worth to a command.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def libraries() -> Iterator[None]:
    """Run the block (a command's imports) with the cyclic collector paused; afterwards
    move everything it made to the permanent generation and restore the collector."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()
