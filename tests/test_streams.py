"""Compiled random streams equal NumPy's: SeedSequence, PCG64 and the ziggurat normal, bit for bit."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from tricopter.streams import (
    STREAM_SIZE,
    bounded_uint64,
    next_double,
    next_uint64,
    standard_normal,
    standard_normals_into,
    stream_state,
)


@nb.njit(cache=True)
def _draw(s, n_raw, n_double, n_normal):
    raw = np.empty(n_raw, dtype=np.uint64)
    for i in range(n_raw):
        raw[i] = next_uint64(s)
    doubles = np.empty(n_double)
    for i in range(n_double):
        doubles[i] = next_double(s)
    normals = np.empty(n_normal)
    for i in range(n_normal):
        normals[i] = standard_normal(s)
    return raw, doubles, normals


SEEDS = (0, 1, 5, 2017, 2**32 - 1, 2**32 + 3, 2**63 - 1, 123456789123456789, 10**30)
KEYS = ((), (0,), (1,), (2,), (0, 0), (0, 2), (1, 15), (2, 5), (7, 3, 9))


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("key", KEYS)
def test_streams_equal_numpy(seed, key):
    s = stream_state(seed, key)
    assert s.shape == (STREAM_SIZE,) and s.dtype == np.uint64
    ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))
    raw, doubles, normals = _draw(s, 500, 500, 20000)
    np.testing.assert_array_equal(raw, ref.bit_generator.random_raw(500))
    np.testing.assert_array_equal(doubles, ref.random(500))
    np.testing.assert_array_equal(normals, ref.standard_normal(20000))


def test_spawned_generators_are_the_keyed_streams():
    """``default_rng(seed).spawn(3)[i].spawn(3)[j]`` (what a run's sensors use) is stream (i, j)."""
    rng = np.random.default_rng(42)
    children = rng.spawn(3)
    for i, child in enumerate(children):
        for j, grandchild in enumerate(child.spawn(3)):
            _, _, normals = _draw(stream_state(42, (i, j)), 0, 0, 1000)
            np.testing.assert_array_equal(normals, grandchild.standard_normal(1000))


def test_the_tail_of_the_ziggurat_is_exercised():
    """About 1 draw in 400 takes the slow paths (wedges, the tail beyond 3.65): 10**6 draws take
    both many times, and still equal NumPy's."""
    _, _, normals = _draw(stream_state(7, (1,)), 0, 0, 10**6)
    ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(7, spawn_key=(1,)))).standard_normal(10**6)
    np.testing.assert_array_equal(normals, ref)
    assert (np.abs(normals) > 3.6541528853610088).sum() > 100


@nb.njit(cache=True)
def _draw_blocks(s, sizes, n_total):
    """Blocks of ``sizes`` (cycled) from ``standard_normals_into``, a single ``standard_normal``
    between blocks, until ``n_total`` draws."""
    out = np.empty(n_total)
    i = k = 0
    while i < n_total:
        m = min(sizes[k % sizes.shape[0]], n_total - i)
        standard_normals_into(s, out[i : i + m])
        i += m
        k += 1
        if i < n_total:
            out[i] = standard_normal(s)
            i += 1
    return out


@pytest.mark.parametrize("seed", [0, 2017, 10**30])
def test_blocks_of_draws_equal_numpy(seed):
    """Normals drawn in blocks of 0 to 12 with the state held in registers, single draws between
    them, are NumPy's sequence bit for bit, the ziggurat's rare paths (about 1 in 400) included
    many times over; the stream ends where NumPy's does."""
    s = stream_state(seed, (2, 5))
    ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(2, 5))))
    normals = _draw_blocks(s, np.array([3, 12, 0, 1, 9, 7]), 300_000)
    np.testing.assert_array_equal(normals, ref.standard_normal(300_000))
    assert (np.abs(normals) > 3.6541528853610088).sum() > 20  # the tail beyond the base strip
    assert next_uint64(s) == ref.bit_generator.random_raw()


def test_negative_seeds_are_refused():
    with pytest.raises(ValueError, match="seed must be >= 0"):
        stream_state(-1)


@nb.njit(cache=True)
def _bounded(s, rng, n):
    out = np.empty(n, dtype=np.uint64)
    for i in range(n):
        out[i] = bounded_uint64(s, rng)
    return out


@pytest.mark.parametrize("high", [2, 7, 2**32 + 1, 2**62 + 12345, 2**63 - 1, 2**64 - 2])
def test_bounded_integers_equal_numpy(high):
    """``bounded_uint64(s, high - 1)`` is ``Generator.integers(0, high, dtype=uint64)`` above the
    32-bit range (Lemire's 128-bit method; a range near 2**64 rejects about half the draws, so the
    redraw path is taken); below it NumPy buffers 32-bit draws and the two differ, so only the
    ranges the project uses (the runs' seeds, ``high = 2**63 - 1``) and the 64-bit ones are used."""
    ref = np.random.Generator(np.random.PCG64(np.random.SeedSequence(3, spawn_key=(1,))))
    got = _bounded(stream_state(3, (1,)), np.uint64(high - 1), 2000)
    if high - 1 <= 0xFFFFFFFF:
        assert got.max() < high  # within range; NumPy's 32-bit path draws differently
        return
    np.testing.assert_array_equal(got, ref.integers(0, high, size=2000, dtype=np.uint64))
