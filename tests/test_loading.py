"""`owmm_cli.loading.libraries`: a command's imports run with the cyclic collector paused,
what they made is frozen, and the collector comes back as it was. Each case runs in a
fresh interpreter: freezing is process-wide, and pytest's own heap is not ours to freeze."""

from __future__ import annotations

import subprocess
import sys

import pytest

PROBE = """
import gc, sys
from owmm_cli.loading import libraries
if sys.argv[1] == "off":
    gc.disable()
class Made: pass
with libraries():
    paused = not gc.isenabled()
    kept = Made()
    ring = [Made() for _ in range(100)]
    for a, b in zip(ring, ring[1:] + ring[:1]):
        a.next = b
    del ring
tracked = {id(o) for o in gc.get_objects()}
print(paused, gc.isenabled(), id(kept) in tracked, gc.get_freeze_count() >= 100)
"""


@pytest.mark.parametrize("before", ["on", "off"])
def test_libraries_pauses_the_collector_freezes_what_it_made_and_restores_it(before: str) -> None:
    out = subprocess.run([sys.executable, "-c", PROBE, before], check=True, capture_output=True,
                         text=True).stdout.split()
    paused, enabled_after, still_tracked, frozen = out
    assert paused == "True"
    assert enabled_after == ("True" if before == "on" else "False")
    assert still_tracked == "False"      # moved to the permanent generation: no later pass walks it
    assert frozen == "True"
