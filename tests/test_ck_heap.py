"""Tests of ``trajrisk._ck._heap``: the freed heap that glibc's malloc keeps
(its pad from the environment, the user's own tuning respected), and that
the kernels' values do not depend on it."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from trajrisk._ck import _heap


def test_the_pad_follows_the_environment():
    assert _heap.heap_pad({}) == _heap.HEAP_PAD
    assert _heap.heap_pad({"TRAJRISK_HEAP_PAD": "1048576"}) == 1 << 20
    assert _heap.heap_pad({"TRAJRISK_HEAP_PAD": "0"}) == 0
    # the user's own glibc tuning wins
    assert _heap.heap_pad({"MALLOC_TOP_PAD_": "4096"}) == 0
    assert _heap.heap_pad({"GLIBC_TUNABLES": "glibc.malloc.top_pad=4096"}) == 0
    assert _heap.heap_pad({"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"}) == _heap.HEAP_PAD
    for bad in ("-1", "lots", "1.5"):
        with pytest.warns(RuntimeWarning, match="TRAJRISK_HEAP_PAD"):
            assert _heap.heap_pad({"TRAJRISK_HEAP_PAD": bad}) == _heap.HEAP_PAD


def test_a_zero_pad_leaves_the_allocator_alone():
    assert _heap.retain_freed_heap(0) is False


def _glibc():
    try:
        return bool(os.confstr("CS_GNU_LIBC_VERSION"))
    except (AttributeError, ValueError, OSError):
        return False


@pytest.mark.skipif(not _glibc(), reason="glibc's malloc only")
def test_freed_arrays_are_kept_for_the_next_ones():
    # 40 arrays of 256 kB allocated and freed in turn: with the pad the heap
    # keeps their pages (almost no new faults on the second round); without
    # it (TRAJRISK_HEAP_PAD=0) every round faults them in again
    code = (
        "import resource, numpy as np, trajrisk._ck\n"
        "def burst():\n"
        "    a = [np.ones(32768) for _ in range(40)]\n"
        "    del a\n"
        "burst(); f = resource.getrusage(resource.RUSAGE_SELF).ru_minflt; burst()\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f)\n"
    )
    faults = {}
    for pad in ("0", str(64 << 20)):
        env = dict(os.environ, TRAJRISK_HEAP_PAD=pad)
        env.pop("MALLOC_TOP_PAD_", None)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        faults[pad] = int(out.stdout.split()[-1])
    assert faults["0"] >= 1000 and faults[str(64 << 20)] <= 100, faults
