"""Per-env random streams: counter-based random numbers keyed by what an env *is* (seed, task,
friction, its index among the envs of that friction), not by where it sits in a batch.

An env's goal draws and a policy's sampling read one stream per env, so an env's episode is the
same whether it runs alone, in a chunk of its friction's envs, or in one batch with every friction
(the property a sweep split over processes or machines relies on). Each stream is Philox4x32-10
(Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011): the env's 64-bit key and
a per-env draw counter go through a bijective mixing function; the k-th draw of an env depends on
its key and k only. The arithmetic is done in int64 torch tensors (32-bit words, products split
so that nothing overflows), on any device, vectorised over the envs.

    streams = RandomStreams(stream_keys(seed=0, task="random", frictions=[0.3, 0.3], ids=[0, 1]))
    u = streams.uniform((4,))            # [2, 4] float32 in [0, 1); advances both counters
    u = streams.uniform((2,), mask)      # [mask.sum(), 2]; only those envs advance
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import torch

_MASK32 = 0xFFFFFFFF
_PHILOX_M = (0xD2511F53, 0xCD9E8D57)
_PHILOX_W = (0x9E3779B9, 0xBB67AE85)
_ROUNDS = 10


def stream_key(seed: int, task: str, friction: float, index: int, purpose: str) -> int:
    """A 64-bit key for one env's stream of one purpose ("goals", "policy", ...): a hash of
    (seed, task, friction (exact binary value), index among the envs of that friction, purpose)."""
    text = f"{int(seed)}|{task}|{float(friction).hex()}|{int(index)}|{purpose}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little")


def stream_keys(
    seed: int, task: str, frictions: Sequence[float], ids: Sequence[int], purpose: str
) -> torch.Tensor:
    """[N] int64 keys (as unsigned 64-bit bit patterns) of N envs, see `stream_key`."""
    if len(frictions) != len(ids):
        raise ValueError(f"{len(frictions)} frictions for {len(ids)} env indices")
    keys = [stream_key(seed, task, mu, i, purpose) for mu, i in zip(frictions, ids, strict=True)]
    return torch.tensor([k - (1 << 64) if k >= 1 << 63 else k for k in keys], dtype=torch.int64)


def _mulhilo(a: torch.Tensor, m: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(high, low) 32-bit words of a * m for 32-bit words a (int64 tensor) and a constant m,
    without int64 overflow: a = a_hi 2^16 + a_lo, each partial product < 2^48."""
    a_lo, a_hi = a & 0xFFFF, a >> 16
    p_lo, p_hi = a_lo * m, a_hi * m
    mid = p_lo + ((p_hi & 0xFFFF) << 16)  # < 2^49
    return (p_hi >> 16) + (mid >> 32), mid & _MASK32


def philox4x32(counter: Sequence[torch.Tensor], key: Sequence[torch.Tensor]) -> list[torch.Tensor]:
    """Philox4x32-10 of four 32-bit counter words and two key words (int64 tensors holding
    values in [0, 2^32), broadcastable); returns four 32-bit words of the same form."""
    c0, c1, c2, c3 = counter
    k0, k1 = key
    for r in range(_ROUNDS):
        if r > 0:
            k0 = (k0 + _PHILOX_W[0]) & _MASK32
            k1 = (k1 + _PHILOX_W[1]) & _MASK32
        hi0, lo0 = _mulhilo(c0, _PHILOX_M[0])
        hi1, lo1 = _mulhilo(c2, _PHILOX_M[1])
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    return [c0, c1, c2, c3]


class RandomStreams:
    """N independent streams of uniform numbers, one per env, each a function of its key and its
    own draw count only. keys: [N] int64 (`stream_keys`)."""

    def __init__(self, keys: torch.Tensor, device: torch.device | str = "cpu"):
        keys = torch.as_tensor(keys, dtype=torch.int64).to(device)
        self.device = keys.device
        self.key = (keys & _MASK32, (keys >> 32) & _MASK32)
        self.count = torch.zeros(keys.shape[0], dtype=torch.int64, device=self.device)

    @property
    def num_envs(self) -> int:
        return self.count.shape[0]

    def uniform(self, shape: Sequence[int] = (), envs: torch.Tensor | None = None) -> torch.Tensor:
        """[n, *shape] float32 uniforms in [0, 1), the next draw of each of the envs `envs` (a
        bool mask [N] or n distinct indices; None: all N); advances those envs' counters by one."""
        shape = tuple(int(s) for s in shape)
        if envs is None:
            index = torch.arange(self.num_envs, device=self.device)
        else:
            envs = torch.as_tensor(envs, device=self.device)
            index = envs.nonzero().flatten() if envs.dtype == torch.bool else envs.long()
        size = 1
        for s in shape:
            size *= s
        blocks = (size + 3) // 4  # four words per Philox block
        count = self.count[index][:, None]
        block = torch.arange(blocks, device=self.device, dtype=torch.int64)[None, :]
        words = philox4x32(
            (count & _MASK32, (count >> 32) & _MASK32, block, torch.zeros_like(block)),
            (self.key[0][index][:, None], self.key[1][index][:, None]),
        )
        bits = torch.stack(words, -1).reshape(len(index), blocks * 4)[:, :size]
        self.count[index] += 1
        # the top 24 bits: every float32 multiple of 2^-24 in [0, 1), never 1.0
        return ((bits >> 8).to(torch.float32) * 2.0**-24).reshape(len(index), *shape)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Each env's draw count [N] (the keys come from the config)."""
        return {"count": self.count.clone()}

    def load_state_dict(self, state: dict) -> None:
        count = torch.as_tensor(state["count"], dtype=torch.int64)
        if count.shape != self.count.shape:
            raise ValueError(f"{count.shape[0]} saved stream counts for {self.num_envs} streams")
        self.count = count.to(self.device).clone()

    def normal(self, shape: Sequence[int] = (), envs: torch.Tensor | None = None) -> torch.Tensor:
        """[n, *shape] float32 standard normals (Box-Muller of one draw of 2 x shape uniforms)."""
        shape = tuple(int(s) for s in shape)
        u = self.uniform((2, *shape), envs)
        radius = torch.sqrt(-2.0 * torch.log1p(-u[:, 0]))  # 1 - u in (0, 1]: finite
        return radius * torch.cos(2.0 * torch.pi * u[:, 1])
