"""Random streams: every episode draws from its own, keyed by the episode's seed.

An episode's randomness comes from five streams, one per purpose (:data:`STREAMS`):
the plant it draws on a randomised profile, its gyro bias, its reference schedule, its
disturbances and its sensor noise.  All five follow from one integer, the episode's
*seed*, so an episode draws the same whatever else runs beside it: alone in a single
environment, as one row of a vector environment, or in a larger grid of the benchmark.

Seeds follow Gymnasium's rules.  ``env.reset(seed=s)`` runs the episode of seed
``s``; a reset without a seed runs the next episode after it (:func:`following_seed`;
an env never seeded first seeds itself from its generator).  A vector environment's
sub-env ``i`` is the single environment seeded ``s + i``, as Gymnasium's
``SyncVectorEnv`` seeds its sub-envs, and ``reset(seed=[s0, s1, ...])`` gives each
sub-env its own.  The benchmark keys each episode by the run's seed, the test's name
and the plant's index, hashed with numpy's :class:`~numpy.random.SeedSequence`
(:func:`episode_seed`).

Inside an environment everything is counter-based, so a batch derives and draws for
all its rows in a few numpy calls: the bits of draw ``j`` of a stream are SplitMix64's
output ``j`` from the stream's 64-bit key (Steele, Lea and Flood, *Fast splittable
pseudorandom number generators*, OOPSLA 2014: Java's ``SplittableRandom``, and the
seeder of the xoshiro generators).  A seed's own stream gives its episode's five keys (draws 0 to 4)
and the seeds of the episodes that follow it (draws 5, 6, ...).  Draws at a reset
(the plant, the bias, a random schedule) come from :class:`RowDraws`, which serves
numpy's ``random``, ``uniform`` and ``standard_normal`` for a batch of episodes, row
``i`` from episode ``i``'s stream alone.  The sensor noise of sample ``k`` is a pure
function of the noise key and ``k`` (:func:`normal_at`), written once over the
backends, so another backend can draw exactly the same.  Disturbances and user
references with only ``build(rng, duration)`` get a full
:class:`numpy.random.Generator` of their stream (:meth:`Episodes.generator`).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .backend import Arrays, Backend

__all__ = [
    "STREAMS",
    "Episodes",
    "EpisodeSeeds",
    "RowDraws",
    "episode_seed",
    "following_seed",
    "cos_turn32",
    "normal_at",
    "uniform_at",
]

#: the streams of an episode, in the order of their keys
STREAMS = ("plant", "bias", "reference", "disturbance", "noise")

_MASK = (1 << 64) - 1
_GAMMA = 0x9E3779B97F4A7C15  # SplitMix64's increment (the golden ratio's 64-bit fraction)
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_TWO_PI = 2.0 * math.pi


def _word(part: int | str) -> int:
    """A non-negative integer of one part of an episode's key (a string is hashed, stably)."""
    if isinstance(part, str):
        return int.from_bytes(hashlib.blake2b(part.encode(), digest_size=8).digest(), "little")
    if isinstance(part, bool) or not isinstance(part, (int, np.integer)) or part < 0:
        raise ValueError(f"an episode key's parts must be non-negative integers or strings, got {part!r}")
    return int(part)


def episode_seed(seed: int, *key: int | str) -> int:
    """The seed of one episode of a suite: ``seed`` (the run's) and the episode's key.

    The benchmark keys an episode by its test's name and its plant's index, so that a
    test draws the same noise alone, in the protocol and in any larger grid.

    >>> episode_seed(0, "step_+45", 0) == episode_seed(0, "step_+45", 0)
    True
    >>> episode_seed(0, "step_+45", 0) == episode_seed(0, "step_-45", 0)
    False
    """
    words = [_word(seed), *(_word(k) for k in key)]
    return int(np.random.SeedSequence(words).generate_state(1, np.uint64)[0])


def check_seeds(seeds: Any) -> np.ndarray:
    """Episode seeds as uint64, refusing what is not a non-negative integer below 2**64."""
    seq = [seeds] if isinstance(seeds, (int, np.integer)) else list(seeds)
    for s in seq:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= int(s) < 2**64:
            raise ValueError(f"an episode's seed must be a non-negative integer below 2**64, got {s!r}")
    return np.array([int(s) for s in seq], dtype=np.uint64)


def _mix(z: Any, xp: Backend) -> Any:
    """SplitMix64's finaliser: a bijection of 64-bit words that scatters every input bit."""
    z = xp.u64((z ^ (z >> 30)) * xp.word(_M1))
    z = xp.u64((z ^ (z >> 27)) * xp.word(_M2))
    return z ^ (z >> 31)


def _bits(key: Any, counter: Any, xp: Backend) -> Any:
    """SplitMix64's output ``counter`` from state ``key``: 64 random bits (ints, or uint64 arrays)."""
    return _mix(xp.u64(key + (counter + 1) * xp.word(_GAMMA)), xp)


def following_seed(seed: Any, count: Any, xp: Backend = Arrays) -> Any:
    """The seed of the ``count``-th episode (0 first) that an environment reset with ``seed`` runs
    after it without a seed: draw ``len(STREAMS) + count`` of the seed's own stream."""
    return _bits(_mix(seed, xp), count + len(STREAMS), xp)


@dataclass(frozen=True)
class EpisodeSeeds:
    """Where each of a number of environments is in its run of episodes: its last seed, the
    episodes it ran since without one, and whether it has been seeded at all.

    A reset with a seed runs that seed's episode; one without runs the next
    :func:`following_seed`; an environment never seeded first seeds itself from its
    generator.  The single env keeps one row, the vector env one per sub-env, so both run
    the same episodes.  :meth:`draw` returns the state after the reset instead of changing
    this one, so a reset that fails leaves it as it was.
    """

    key: np.ndarray
    count: np.ndarray
    keyed: np.ndarray

    @classmethod
    def start(cls, n: int) -> EpisodeSeeds:
        return cls(np.zeros(n, dtype=np.uint64), np.zeros(n, dtype=np.uint64), np.zeros(n, dtype=bool))

    def draw(
        self, rows: np.ndarray, seeds: Sequence[int | None] | None, rng: np.random.Generator
    ) -> tuple[Episodes, EpisodeSeeds]:
        """The episodes of ``rows`` (``seeds``: one per environment, ``None`` for its next), and the state after."""
        key, count, keyed = self.key.copy(), self.count.copy(), self.keyed.copy()
        given = np.array([seeds is not None and seeds[i] is not None for i in rows.tolist()], dtype=bool)
        if given.any():
            assert seeds is not None
            key[rows[given]] = check_seeds([seeds[i] for i in rows[given].tolist()])
        fresh = rows[~given & ~keyed[rows]]  # never seeded: as if seeded from the generator
        key[fresh] = rng.integers(2**63, size=fresh.size, dtype=np.uint64)
        count[rows[given]] = count[fresh] = 0
        follow = ~given & keyed[rows]
        episode = key[rows].copy()
        episode[follow] = following_seed(key[rows[follow]], count[rows[follow]])
        count[rows[follow]] += 1
        keyed[rows] = True
        return Episodes.of(episode), EpisodeSeeds(key, count, keyed)


@dataclass(frozen=True)
class Episodes:
    """The random streams of a batch of episodes, one row per episode (one row for a single env).

    ``keys[i, j]`` is the 64-bit key of episode ``i``'s stream ``STREAMS[j]``: draw ``j`` of
    the SplitMix64 stream of ``seeds[i]`` (scrambled), computed for the whole batch at once.
    """

    seeds: np.ndarray
    keys: np.ndarray

    @classmethod
    def of(cls, seeds: Any) -> Episodes:
        """The episodes of these seeds (one seed: one episode)."""
        s = check_seeds(seeds)
        j = np.arange(len(STREAMS), dtype=np.uint64)
        return cls(s, _bits(_mix(s, Arrays)[:, None], j[None, :], Arrays))

    @classmethod
    def coerce(cls, source: Any, n: int) -> Episodes:
        """``n`` episodes from an :class:`Episodes`, a seed or ``n`` seeds, or a generator to draw seeds from."""
        if isinstance(source, np.random.Generator):
            return cls.of(source.integers(2**63, size=n).tolist())
        eps = source if isinstance(source, Episodes) else cls.of(source)
        if len(eps) != n:
            raise ValueError(f"expected {n} episode seed(s) (one per reset row), got {len(eps)}")
        return eps

    def __len__(self) -> int:
        return self.seeds.size

    def key(self, stream: str) -> np.ndarray:
        """Each episode's key of ``stream``, uint64."""
        return self.keys[:, STREAMS.index(stream)]

    def draws(self, stream: str) -> RowDraws:
        """Row-parallel draws of ``stream``, row ``i`` from episode ``i`` alone."""
        return RowDraws(self.key(stream))

    def generator(self, row: int, stream: str) -> np.random.Generator:
        """A numpy generator of episode ``row``'s ``stream`` (for draws :class:`RowDraws` does not serve)."""
        return np.random.default_rng(int(self.keys[row, STREAMS.index(stream)]))

    def row(self, i: int) -> Episodes:
        """Episode ``i`` alone."""
        return Episodes(self.seeds[i : i + 1], self.keys[i : i + 1])


def uniform_at(key: Any, counter: Any, xp: Backend = Arrays) -> Any:
    """Draw ``counter`` of the stream ``key``, uniform on [0, 1) (53 bits)."""
    return xp.u64_to_float(_bits(key, counter, xp) >> 11) * 2.0**-53


def normal_at(key: Any, counter: Any, xp: Backend = Arrays) -> Any:
    """Standard-normal draw ``counter`` of the stream ``key``: the sensor noise of sample ``counter``
    of an episode.

    Box-Muller of the two 32-bit halves of the stream's draw ``counter`` (its tails end at
    6.66 standard deviations), the angle's cosine from :func:`cos_turn32`.  ``key`` and
    ``counter`` are ints (``xp = Floats``) or uint64 arrays (``Arrays``, ``Jax``).
    """
    z = _bits(key, counter, xp)
    return _box_muller(xp.u64_to_float(z >> 32) * 2.0**-32, cos_turn32(z & 0xFFFFFFFF, xp), xp)


#: the turn's split of :func:`cos_turn32`: a table of ``2**_TABLE_BITS`` angles, a series between them
_TABLE_BITS = 12
_REST_BITS = 32 - _TABLE_BITS


def _turn_tables() -> tuple[np.ndarray, np.ndarray]:
    """``cos`` and ``sin`` of ``2 pi j / 2**_TABLE_BITS`` for every ``j``, correctly rounded, the same on every machine.

    The first octant is computed in decimal arithmetic at 40 digits, in a context of its own
    (a rotation by the table's step, from its Taylor series), and the rest follows by the
    exact symmetries of the circle, so no platform's ``cos`` or ``long double``, and no
    caller's decimal settings, enter the tables.
    """
    import decimal

    with decimal.localcontext(decimal.Context(prec=40)):
        pi = decimal.Decimal("3.141592653589793238462643383279502884197169399375")
        n = 1 << _TABLE_BITS
        step = 2 * pi / n
        c1, s1, term = decimal.Decimal(1), decimal.Decimal(0), decimal.Decimal(1)
        for k in range(1, 30):  # cos and sin of one step (about 1.5e-3 rad: the terms vanish by k = 10)
            term = term * step / k
            if k % 2:
                s1 = s1 + term if k % 4 == 1 else s1 - term
            else:
                c1 = c1 + term if k % 4 == 0 else c1 - term
        octant = n // 8
        cs, sn = [decimal.Decimal(1)], [decimal.Decimal(0)]
        for _ in range(octant):
            c, s = cs[-1], sn[-1]
            cs.append(c * c1 - s * s1)
            sn.append(s * c1 + c * s1)
        co = [float(x) for x in cs]  # correctly rounded: decimal to binary rounds to nearest
        si = [float(x) for x in sn]
    quarter = n // 4
    cos_t, sin_t = np.empty(n), np.empty(n)
    for j in range(n):
        q, r = divmod(j, quarter)
        cj, sj = (co[r], si[r]) if r <= octant else (si[quarter - r], co[quarter - r])
        for _ in range(q):  # a quarter turn: (c, s) -> (-s, c)
            cj, sj = -sj, cj
        cos_t[j], sin_t[j] = cj, sj
    return cos_t, sin_t


_COS_TABLE, _SIN_TABLE = _turn_tables()
_REST_ANGLE = _TWO_PI * 2.0**-32  # one unit of the rest, rad


def cos_turn32(m: Any, xp: Backend = Arrays) -> Any:
    """``cos(2 pi m / 2**32)`` for unsigned 32-bit integers ``m``, ``0 <= m < 2**32``: Box-Muller's cosine.

    ``m`` is an int (``xp = Floats``) or an array of uint64 (``Arrays``, ``Jax``).  The turn's
    top 12 bits pick an angle of a correctly rounded table; the rest, an angle ``b`` below
    ``2 pi / 4096``, enters through ``cos(a + b) = cos a - (cos a (1 - cos b) + sin a sin b)``
    with the short Taylor series of ``1 - cos b`` and ``sin b``.  Within about 2**-53
    (absolute) of the exact cosine (``tests/test_streams.py`` holds it to a 64-bit reference),
    the same on every backend, and a few times cheaper on arrays than numpy's ``cos``, which
    has no vector kernel for float64.
    """
    hi = m >> _REST_BITS
    b = xp.u64_to_float(m & ((1 << _REST_BITS) - 1)) * _REST_ANGLE
    c, s = xp.take(_COS_TABLE, hi), xp.take(_SIN_TABLE, hi)
    # in place: every value here is a new array (or a float, or an immutable JAX array, which rebind);
    # neither the input nor the tables are written
    b2 = b * b
    rest = b2 * (1.0 / 120.0)
    rest -= 1.0 / 6.0
    rest *= b2
    rest += 1.0
    rest *= b  # sin b
    rest *= s
    omc = b2 * (-1.0 / 24.0)
    omc += 0.5
    omc *= b2  # 1 - cos b
    omc *= c
    omc += rest
    return c - omc


def _box_muller(u: Any, cos_v: Any, xp: Backend) -> Any:
    """A standard normal from a uniform ``u`` on [0, 1) and ``cos(2 pi v)`` of another, ``v``."""
    return xp.sqrt(-2.0 * xp.log(1.0 - u)) * cos_v


class RowDraws:
    """numpy's ``random``, ``uniform`` and ``standard_normal`` for a batch of episodes, row ``i`` from
    stream ``keys[i]`` alone.

    ``size`` puts the rows first: ``(n, ...)``, or ``None`` or ``n`` for one draw per row.
    Each call takes the next draws of every row's stream, so a row's values depend only
    on its key and the sizes asked for, never on the other rows.
    """

    def __init__(self, keys: np.ndarray) -> None:
        self.keys = np.asarray(keys, dtype=np.uint64).reshape(-1)
        self.count = 0

    def __len__(self) -> int:
        return self.keys.size

    def random(self, size: Any = None) -> np.ndarray:
        n = self.keys.size
        shape = (n,) if size is None else tuple(np.atleast_1d(np.asarray(size, dtype=np.int64)).tolist())
        if not shape or shape[0] != n:
            raise ValueError(f"RowDraws draws one row per episode: size must start with {n}, got {size!r}")
        m = math.prod(shape[1:])
        j = np.arange(self.count, self.count + m, dtype=np.uint64)
        self.count += m
        return uniform_at(self.keys[:, None], j[None, :], Arrays).reshape(shape)

    def uniform(self, low: Any = 0.0, high: Any = 1.0, size: Any = None) -> np.ndarray:
        return low + (np.asarray(high) - low) * self.random(size)

    def standard_normal(self, size: Any = None) -> np.ndarray:
        u = self.random(size)
        return _box_muller(u, np.cos(_TWO_PI * self.random(size)), Arrays)
