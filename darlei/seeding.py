"""Seeds derived from one recorded run seed, without hand-made seed arithmetic.

Every random draw in darlei comes from a generator made here: a root seed plus a path of
integer or string keys ("candidate", 17) names one independent stream (NumPy's SeedSequence
spawn keys), so adding a new consumer never shifts the draws of another.
"""

from __future__ import annotations

import hashlib

import numpy as np


def _key_to_int(key: int | str) -> int:
    if isinstance(key, bool):
        raise TypeError("seed keys must be int or str, not bool")
    if isinstance(key, int):
        if key < 0:
            raise ValueError(f"seed keys must be non-negative, got {key}")
        return key
    digest = hashlib.blake2b(key.encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def seed_sequence(seed: int, *keys: int | str) -> np.random.SeedSequence:
    """The SeedSequence of the stream named by `keys` under the root `seed`."""
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return np.random.SeedSequence(entropy=seed, spawn_key=tuple(_key_to_int(k) for k in keys))


def rng(seed: int, *keys: int | str) -> np.random.Generator:
    """A NumPy generator for the stream named by `keys` under the root `seed`."""
    return np.random.default_rng(seed_sequence(seed, *keys))


def derive_seed(seed: int, *keys: int | str) -> int:
    """A 63-bit integer seed for libraries that want an int (torch, MuJoCo noise)."""
    return int(seed_sequence(seed, *keys).generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
