"""Counter-based random numbers: one independent stream per learner, addressed by (seed, stream, counter).

Every random number a learner draws is a pure function of its own seed, a stream id (exploration noise, evader
starts, ε-greedy, …) and its own counter (its step or episode number).  So

- learner ``k`` of a batch draws exactly what a single run with seed ``seed + k`` draws, whatever the batch;
- resuming a run needs no generator state: the counters are in the checkpoint anyway;
- draws are a few fused integer ops on whole tensors, with no Python loop over learners and no host sync, so
  they live happily inside a ``torch.compile``-d tick.

The hash is Wellons' ``lowbias32`` (a bijection on 32-bit words) applied three times to mix counter, seed and
stream.  All arithmetic stays below 2**63 in int64, so there is no signed overflow anywhere.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

_MASK32 = 0xFFFFFFFF

# Streams: fixed ids so that adding a new kind of draw never changes the existing ones.  Each kind of draw a role
# makes has one id for the pursuer (below) and that id + EVADER_OFFSET for the evader, so the two learning players
# of case 3 never draw from one stream; `role_stream` and `stream_for` compute them.
EXPLORATION = 1  # an agent's exploration noise (QLFIS, Dai et al.); the `stream` an agent is given
EVADER_START = 3  # the trainer: each episode's evader start, among the training starts (no role)
EPSILON_GREEDY = 4  # Q(λ)-learning: whether to explore (eq. (41))
RANDOM_ACTION = 5  # Q(λ)-learning: which random action
CRITIC_INIT = 11  # Dai et al.: the critic network's initial weights
GAME_START = 6  # a game's own random start (classic control, random pursuer rings): counter = episode × draws + i
KMEANS_INIT = 21  # fuzzytorch.nn.init: k-means++ / fuzzy c-means starts (no role): counter = the centre's index
EVADER_OFFSET = 100  # the evader's id of a kind of draw is the pursuer's + 100
SECOND_UNIFORM_OFFSET = 1000  # normal(): Box–Muller's second uniform comes from stream + 1000


def role_stream(role: str, kind: int = EXPLORATION, roles: tuple[str, ...] | None = None) -> int:
    """The stream of draws of ``kind`` (a pursuer's id above) made for ``role``: "pursuer" or "evader" of the
    two-car game, or the role of index ``i`` in a game's ``roles`` (``kind + i × EVADER_OFFSET``: the first role
    draws what a pursuer would; a game's own role named "evader" is its index's, not the two-car one's).  From the
    tenth role on, each block of ten skips one block of
    :data:`SECOND_UNIFORM_OFFSET` (``+ 1000 × (i // 10)``), so no role's stream is another's Box–Muller second
    uniform (role 10 would otherwise draw role 0's)."""
    if role in ("pursuer", "evader") and (roles is None or set(roles) <= {"pursuer", "evader"}):
        return kind + (EVADER_OFFSET if role == "evader" else 0)
    if roles is None or role not in roles:
        raise ValueError(f"role must be 'pursuer', 'evader' or one of the game's roles {roles}, got {role!r}")
    i = roles.index(role)
    return kind + EVADER_OFFSET * i + SECOND_UNIFORM_OFFSET * (i // (SECOND_UNIFORM_OFFSET // EVADER_OFFSET))


def stream_for(exploration: int, kind: int) -> int:
    """The stream of ``kind`` for the role whose exploration stream is ``exploration`` (the ``stream`` an agent is
    built with): ``stream_for(role_stream(role), kind) == role_stream(role, kind)``."""
    return exploration + kind - EXPLORATION


def _mul32(x: Tensor, constant: int) -> Tensor:
    """``x * constant mod 2**32`` for ``0 <= x < 2**32``, in 16-bit halves so no product exceeds 2**48."""
    low, high = constant & 0xFFFF, constant >> 16
    return (x * low + (((x * high) & 0xFFFF) << 16)) & _MASK32


def _lowbias32(x: Tensor) -> Tensor:
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


def learner_keys(seed: int, learners: int) -> Tensor:
    """32-bit keys for learners ``seed, seed + 1, …``: learner ``k``'s key depends only on ``seed + k``."""
    keys = [int(np.random.SeedSequence(seed + k).generate_state(1, np.uint32)[0]) for k in range(learners)]
    return torch.tensor(keys, dtype=torch.int64)


def _mix(keys: Tensor, counter: Tensor) -> Tensor:
    return _lowbias32(_lowbias32(counter.to(torch.int64) & _MASK32) ^ keys)


def _with_stream(mixed: Tensor, stream: int | Tensor) -> Tensor:
    """``stream`` a Python int (one stream for every element: a constant), or an int64 tensor broadcast against
    ``mixed`` (a stream per element: roles stacked in one batch, :meth:`fuzzytorch.agents.base.Agent.stacked`);
    both hash it by the same ``lowbias32``, so an element draws the same bits either way."""
    hashed = _lowbias32_int(stream) if isinstance(stream, int) else _lowbias32(stream.to(torch.int64) & _MASK32)
    return _lowbias32(mixed ^ hashed)


def _lowbias32_int(x: int) -> int:
    """:func:`_lowbias32` of a Python int (a stream id is a constant: no tensor ops needed)."""
    x ^= x >> 16
    x = (x * 0x7FEB352D) & _MASK32
    x ^= x >> 15
    x = (x * 0x846CA68B) & _MASK32
    return x ^ (x >> 16)


def random_bits(keys: Tensor, stream: int | Tensor, counter: Tensor) -> Tensor:
    """32 random bits (as int64 in ``[0, 2**32)``) per element, a pure function of (key, stream, counter); ``stream``
    an int, or an int64 tensor of one stream per element (broadcast: the same bits as each element's int)."""
    return _with_stream(_mix(keys, counter), stream)


def _to_uniform(bits: Tensor, dtype: torch.dtype) -> Tensor:
    return (bits.to(dtype) + 0.5) * (1.0 / 2**32)


def uniform(keys: Tensor, stream: int | Tensor, counter: Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
    """Uniform numbers in the open interval (0, 1)."""
    return _to_uniform(random_bits(keys, stream, counter), dtype)


def normal(keys: Tensor, stream: int | Tensor, counter: Tensor, dtype: torch.dtype = torch.float64) -> Tensor:
    """Standard normal numbers by Box–Muller on two uniforms drawn from streams ``stream`` and
    ``stream + SECOND_UNIFORM_OFFSET``."""
    mixed = _mix(keys, counter)  # shared by both uniforms
    u1 = _to_uniform(_with_stream(mixed, stream), dtype)
    u2 = _to_uniform(_with_stream(mixed, stream + SECOND_UNIFORM_OFFSET), dtype)
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos((2.0 * math.pi) * u2)


def randint(keys: Tensor, stream: int | Tensor, counter: Tensor, high: int) -> Tensor:
    """Integers in ``[0, high)`` (the modulo bias is below ``high / 2**32``)."""
    return random_bits(keys, stream, counter) % high


class BlockedNormal:
    """``normal(keys, stream, steps)`` served from a cache of ``block`` consecutive counters per learner.

    Eager PyTorch pays a few microseconds per op, and a draw is ~40 integer ops; computing ``block`` counters at
    once makes a tick's draw two cheap ops.  The values are exactly those of :func:`normal`, so the cache is not
    state: a resumed run refills it from the counters.
    """

    def __init__(self, keys: Tensor, stream: int, block: int = 1024, dtype: torch.dtype = torch.float64) -> None:
        self.keys = keys.view(-1, 1)
        self.stream = stream
        self.block = block
        self.dtype = dtype
        self._base: Tensor | None = None
        self._values: Tensor | None = None
        self._offsets = torch.arange(block, device=keys.device)

    def __call__(self, steps: Tensor) -> Tensor:
        offset = steps - self._base if self._base is not None else None
        if offset is None or bool(((offset < 0) | (offset >= self.block)).any()):
            self._base = steps.clone()
            self._values = normal(self.keys, self.stream, steps.view(-1, 1) + self._offsets, self.dtype)
            offset = torch.zeros_like(steps)
        return self._values.gather(1, offset.view(-1, 1)).view(-1)
