"""Random streams inside compiled code: NumPy's ``SeedSequence``, ``PCG64`` and normal draws.

Every random number of a run comes from streams derived from the run's seed exactly as NumPy
derives them: stream ``key`` of seed ``s`` is ``PCG64(SeedSequence(s, spawn_key=key))``, which is
what ``numpy.random.default_rng(s).spawn(...)`` gives; :func:`standard_normal` draws with NumPy's
256-layer ziggurat (``Generator.standard_normal``). The values are NumPy's, bit for bit
(``tests/test_streams.py`` checks millions of draws against NumPy itself); what is gained is that
a compiled kernel seeds and draws without a Python object per stream, so a batch of ten
thousand runs seeds them all inside one call.

A stream is a ``uint64`` array of :data:`STREAM_SIZE` words: the 128-bit LCG state (high, low)
and its increment (high, low). Arithmetic that wraps goes through :func:`mul64`, :func:`add64`,
:func:`mul32`, :func:`sub32` and :func:`mul_wide`, native ``uint64``/``i128`` operations when compiled and Python
integers when numba's JIT is disabled (NumPy scalars would warn on the wrap-around).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload
from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r

__all__ = [
    "STREAM_SIZE",
    "SharedStreams",
    "bounded_uint64",
    "entropy_words",
    "keyed_streams",
    "next_double",
    "next_uint64",
    "seed_stream",
    "standard_normal",
    "standard_normals_into",
    "store_stream",
    "stream_of",
    "stream_state",
]

STREAM_SIZE = 4
S_STATE_HI, S_STATE_LO, S_INC_HI, S_INC_LO = 0, 1, 2, 3
_MASK64 = (1 << 64) - 1
_MASK32 = (1 << 32) - 1
_U64 = np.uint64
_PCG_MULT_HI = _U64(2549297995355413924)
_PCG_MULT_LO = _U64(4865540595714422341)
# SeedSequence's hash constants (numpy/random/bit_generator.pyx)
_INIT_A = _U64(0x43B0D7E5)
_MULT_A = _U64(0x931E8875)
_INIT_B = _U64(0x8B51F9DD)
_MULT_B = _U64(0x58F38DED)
_MIX_MULT_L = _U64(0xCA01F9DD)
_MIX_MULT_R = _U64(0x4973F715)
_M32 = _U64(0xFFFFFFFF)
_POOL_SIZE = 4
_DOUBLE_UNIT = 1.0 / 9007199254740992.0
_KI = ki_double.astype(np.uint64)
_WI = wi_double.astype(np.float64)
_FI = fi_double.astype(np.float64)


# -- wrapping arithmetic: native when compiled, Python integers when not ------------------------------------
def mul64(a, b):
    """``a * b mod 2**64``."""
    return _U64((int(a) * int(b)) & _MASK64)


def add64(a, b):
    """``a + b mod 2**64``."""
    return _U64((int(a) + int(b)) & _MASK64)


def mul32(a, b):
    """``a * b mod 2**32`` (as uint64)."""
    return _U64((int(a) * int(b)) & _MASK32)


def sub32(a, b):
    """``a - b mod 2**32`` (as uint64)."""
    return _U64((int(a) - int(b)) & _MASK32)


def mul_wide(a, b):
    """The 128-bit product of two uint64 as ``(high, low)``."""
    p = int(a) * int(b)
    return _U64(p >> 64), _U64(p & _MASK64)


@overload(mul64, jit_options={"cache": True})
def _mul64(a, b):
    return lambda a, b: a * b


@overload(add64, jit_options={"cache": True})
def _add64(a, b):
    return lambda a, b: a + b


@overload(mul32, jit_options={"cache": True})
def _mul32(a, b):
    return lambda a, b: (a * b) & _M32


@overload(sub32, jit_options={"cache": True})
def _sub32(a, b):
    return lambda a, b: (a - b) & _M32


@intrinsic
def _mul_wide_i128(typingctx, a, b):
    signature = types.UniTuple(types.uint64, 2)(types.uint64, types.uint64)

    def codegen(context, builder, sig, args):
        i128, i64 = ir.IntType(128), ir.IntType(64)
        p = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        hi = builder.trunc(builder.lshr(p, ir.Constant(i128, 64)), i64)
        lo = builder.trunc(p, i64)
        return context.make_tuple(builder, sig.return_type, [hi, lo])

    return signature, codegen


@overload(mul_wide, jit_options={"cache": True})
def _mul_wide(a, b):
    return lambda a, b: _mul_wide_i128(a, b)


# -- SeedSequence --------------------------------------------------------------------------------------------
def entropy_words(seed: int) -> np.ndarray:
    """A non-negative integer seed as SeedSequence reads it: 32-bit words, least significant first."""
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"a seed must be >= 0, got {seed}")
    words = [0] if seed == 0 else []
    while seed > 0:
        words.append(seed & _MASK32)
        seed >>= 32
    return np.array(words, dtype=np.uint64)


@nb.njit(cache=True, inline="always")
def _hashmix(value, hash_const):
    """``(mixed value, next hash constant)``."""
    value = value ^ hash_const[0]
    hash_const[0] = mul32(hash_const[0], _MULT_A)
    value = mul32(value, hash_const[0])
    return value ^ (value >> _U64(16))


@nb.njit(cache=True, inline="always")
def _mix(x, y):
    result = sub32(mul32(_MIX_MULT_L, x), mul32(_MIX_MULT_R, y))
    return result ^ (result >> _U64(16))


@nb.njit(cache=True)
def _pool(entropy, key):
    """SeedSequence's entropy pool of ``entropy`` words and spawn ``key`` (one word per key entry
    below 2**32). With a key, short entropy is padded with zeros to the pool size first."""
    n_run = entropy.shape[0]
    if key.shape[0] > 0 and n_run < _POOL_SIZE:
        n_run = _POOL_SIZE
    n = n_run + key.shape[0]
    words = np.zeros(n, dtype=np.uint64)
    for i in range(entropy.shape[0]):
        words[i] = entropy[i]
    for i in range(key.shape[0]):
        words[n_run + i] = key[i]
    pool = np.zeros(_POOL_SIZE, dtype=np.uint64)
    hash_const = np.full(1, _INIT_A, dtype=np.uint64)
    for i in range(_POOL_SIZE):
        pool[i] = _hashmix(words[i] if i < n else _U64(0), hash_const)
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hash_const))
    for i_src in range(_POOL_SIZE, n):
        for i_dst in range(_POOL_SIZE):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(words[i_src], hash_const))
    return pool


@nb.njit(cache=True)
def _generate_state_u64(pool, n_words):
    """``SeedSequence.generate_state(n_words, uint64)``."""
    out = np.zeros(n_words, dtype=np.uint64)
    hash_const = _INIT_B
    for i in range(2 * n_words):
        value = pool[i % _POOL_SIZE] ^ hash_const
        hash_const = mul32(hash_const, _MULT_B)
        value = mul32(value, hash_const)
        value = value ^ (value >> _U64(16))
        if i % 2 == 0:
            out[i // 2] = value
        else:
            out[i // 2] |= value << _U64(32)
    return out


# -- PCG64 ---------------------------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _advance(hi, lo, inc_hi, inc_lo):
    """``state * MULT + inc (mod 2**128)`` of the state ``(hi, lo)``: the new ``(hi, lo)``."""
    p_hi, p_lo = mul_wide(lo, _PCG_MULT_LO)
    p_hi = add64(p_hi, add64(mul64(lo, _PCG_MULT_HI), mul64(hi, _PCG_MULT_LO)))
    new_lo = add64(p_lo, inc_lo)
    carry = _U64(1) if new_lo < p_lo else _U64(0)
    return add64(add64(p_hi, inc_hi), carry), new_lo


@nb.njit(cache=True, inline="always")
def _output(hi, lo):
    """PCG64's XSL-RR output of the state ``(hi, lo)``: 64 random bits."""
    rot = hi >> _U64(58)
    v = hi ^ lo
    return (v >> rot) | (v << ((_U64(64) - rot) & _U64(63)))


@nb.njit(cache=True, inline="always")
def _step(s):
    """``state = state * MULT + inc (mod 2**128)``."""
    s[S_STATE_HI], s[S_STATE_LO] = _advance(s[S_STATE_HI], s[S_STATE_LO], s[S_INC_HI], s[S_INC_LO])


@nb.njit(cache=True)
def seed_stream(entropy, key, out):
    """Seed ``out`` (a :data:`STREAM_SIZE` uint64 array) as ``PCG64(SeedSequence(entropy,
    spawn_key=key))``: ``entropy`` from :func:`entropy_words`, ``key`` the spawn key as uint64."""
    seed = _generate_state_u64(_pool(entropy, key), 4)
    init_hi, init_lo, seq_hi, seq_lo = seed[0], seed[1], seed[2], seed[3]
    out[S_STATE_HI] = _U64(0)
    out[S_STATE_LO] = _U64(0)
    out[S_INC_HI] = (seq_hi << _U64(1)) | (seq_lo >> _U64(63))
    out[S_INC_LO] = (seq_lo << _U64(1)) | _U64(1)
    _step(out)
    lo = add64(out[S_STATE_LO], init_lo)
    carry = _U64(1) if lo < init_lo else _U64(0)
    out[S_STATE_HI] = add64(add64(out[S_STATE_HI], init_hi), carry)
    out[S_STATE_LO] = lo
    _step(out)


@nb.njit(cache=True, inline="always")
def next_uint64(s):
    """The next 64 random bits of stream ``s`` (PCG64's XSL-RR output of the stepped state)."""
    _step(s)
    return _output(s[S_STATE_HI], s[S_STATE_LO])


@nb.njit(cache=True, inline="always")
def next_double(s):
    """A uniform draw in [0, 1) with 53 random bits."""
    return float(next_uint64(s) >> _U64(11)) * _DOUBLE_UNIT


@nb.njit(cache=True)
def bounded_uint64(s, rng):
    """``Generator.integers``' draw in ``[0, rng]`` (``0 < rng < 2**64 - 1``): Lemire's multiply
    and reject on the 128-bit product, as NumPy's ``bounded_lemire_uint64``."""
    excl = rng + _U64(1)
    hi, lo = mul_wide(next_uint64(s), excl)
    if lo < excl:
        threshold = (_U64(0xFFFFFFFFFFFFFFFF) - rng) % excl
        while lo < threshold:
            hi, lo = mul_wide(next_uint64(s), excl)
    return hi


@nb.njit(cache=True, inline="always")
def _candidate(r):
    """The ziggurat's candidate from 64 random bits: ``(layer, |mantissa|, signed value)``.

    The sign is a multiplication by +-1 and the 52-bit mantissa converts as a signed integer (both
    exact, so the value is NumPy's); a branch on the random sign bit would be mispredicted half
    the time."""
    idx = r & _U64(0xFF)
    r = r >> _U64(8)
    rabs = (r >> _U64(1)) & _U64(0x000FFFFFFFFFFFFF)
    sign = 1.0 - 2.0 * float(np.int64(r & _U64(1)))
    return idx, rabs, float(np.int64(rabs)) * _WI[idx] * sign


@nb.njit(cache=True)
def _ziggurat_tail(s, idx, rabs, x):
    """The ziggurat's rare paths (about 1 % of draws): the wedge test of layer ``idx`` for the
    candidate ``x``, the base strip's tail, and the redraws that follow a rejection."""
    while True:
        if idx == 0:
            while True:
                xx = -ziggurat_nor_inv_r * math.log1p(-next_double(s))
                yy = -math.log1p(-next_double(s))
                if yy + yy > xx * xx:
                    return -(ziggurat_nor_r + xx) if (rabs >> _U64(8)) & _U64(1) else ziggurat_nor_r + xx
        elif (_FI[idx - 1] - _FI[idx]) * next_double(s) + _FI[idx] < math.exp(-0.5 * x * x):
            return x
        idx, rabs, x = _candidate(next_uint64(s))
        if rabs < _KI[idx]:
            return x


@nb.njit(cache=True, inline="always")
def standard_normal(s):
    """One ``Generator.standard_normal()`` draw from stream ``s`` (NumPy's ziggurat).

    The common case (a point inside its layer's rectangle, 99 % of draws) is inlined where it is
    drawn; the rest is :func:`_ziggurat_tail`, a call.
    """
    idx, rabs, x = _candidate(next_uint64(s))
    if rabs < _KI[idx]:
        return x
    return _ziggurat_tail(s, idx, rabs, x)


@nb.njit(cache=True, inline="always")
def standard_normals_into(s, out):
    """``out.shape[0]`` draws of :func:`standard_normal` from stream ``s`` into ``out``, in order:
    the values of that many calls, bit for bit.

    The stream's state stays in registers through the block and is written back once (and before
    a rare path, which reads it from ``s``); a call per draw goes through memory between draws,
    which costs about twice as much per draw (docs/simulation.md)."""
    hi, lo, inc_hi, inc_lo = s[S_STATE_HI], s[S_STATE_LO], s[S_INC_HI], s[S_INC_LO]
    for i in range(out.shape[0]):
        hi, lo = _advance(hi, lo, inc_hi, inc_lo)
        idx, rabs, x = _candidate(_output(hi, lo))
        if rabs >= _KI[idx]:
            s[S_STATE_HI], s[S_STATE_LO] = hi, lo
            x = _ziggurat_tail(s, idx, rabs, x)
            hi, lo = s[S_STATE_HI], s[S_STATE_LO]
        out[i] = x
    s[S_STATE_HI], s[S_STATE_LO] = hi, lo


def stream_state(seed: int, key: tuple[int, ...] = ()) -> np.ndarray:
    """Stream ``key`` of ``seed`` (a fresh :data:`STREAM_SIZE` array), for Python callers."""
    out = np.zeros(STREAM_SIZE, dtype=np.uint64)
    seed_stream(entropy_words(seed), np.array(key, dtype=np.uint64), out)
    return out


def _words(entropy) -> np.ndarray:
    """SeedSequence's entropy (an integer or a sequence of them) as 32-bit words."""
    if isinstance(entropy, (int, np.integer)):
        return entropy_words(int(entropy))
    return np.concatenate([entropy_words(int(e)) for e in entropy]).astype(np.uint64)


def keyed_streams(seed_seq: np.random.SeedSequence, keys) -> np.ndarray:
    """The streams ``PCG64(SeedSequence(entropy, spawn_key=seed_seq.spawn_key + key))`` for every
    ``key`` of ``keys``, as a ``(len(keys), STREAM_SIZE)`` array: the grandchildren
    ``Generator.spawn`` would give, without making them."""
    words = _words(seed_seq.entropy)
    out = np.zeros((len(keys), STREAM_SIZE), dtype=np.uint64)
    for i, key in enumerate(keys):
        seed_stream(words, np.array((*seed_seq.spawn_key, *key), dtype=np.uint64), out[i])
    return out


def stream_of(generator: np.random.Generator) -> np.ndarray:
    """A copy of a PCG64 Generator's current state as a stream (draws from it continue the
    Generator's sequence; :func:`store_stream` writes them back)."""
    state = generator.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise TypeError(
            "compiled parts draw from PCG64 streams: give a numpy.random.default_rng(...) Generator, "
            f"not one on {state.get('bit_generator')}"
        )
    s, inc = state["state"]["state"], state["state"]["inc"]
    return np.array([s >> 64, s & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)


def store_stream(generator: np.random.Generator, stream: np.ndarray) -> None:
    """Advance a PCG64 Generator to where the stream copied by :func:`stream_of` now is."""
    state = generator.bit_generator.state
    state["state"] = {
        "state": (int(stream[S_STATE_HI]) << 64) | int(stream[S_STATE_LO]),
        "inc": (int(stream[S_INC_HI]) << 64) | int(stream[S_INC_LO]),
    }
    generator.bit_generator.state = state


class SharedStreams:
    """Compiled draws from Python Generators: ``with SharedStreams(gens) as s:`` gives their states
    as a ``(len(gens), STREAM_SIZE)`` array and, on the way out, advances each Generator by what was
    drawn from its row, as if the draws had been made from the Generator itself."""

    def __init__(self, generators) -> None:
        self.generators = tuple(generators)

    def __enter__(self) -> np.ndarray:
        self.array = np.array([stream_of(g) for g in self.generators], dtype=np.uint64).reshape(-1, STREAM_SIZE)
        return self.array

    def __exit__(self, *exc) -> None:
        for g, row in zip(self.generators, self.array, strict=True):
            store_stream(g, row)
