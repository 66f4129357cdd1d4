"""The random numbers of the plant: xoshiro256** seeded by splitmix64, Box-Muller normals.

The plant FMU (fmus/UVMSPlant/model.c) draws its Gauss-Markov current and its sensor noise from this
generator, and the numpy reference (uvms_fmu.simulate, uvms_fmu.currents) draws from this twin of it,
so a run with current noise or sensor noise is the same run on both backends, draw for draw:

    from uvms_fmu.rng import PlantRNG
    r = PlantRNG(7)
    r.standard_normal(3)          # the three normals the FMU's rng_normal() gives after rng_seed(7)

Definition (the C code is the same, line by line):
- state s[0..3] = four successive splitmix64 outputs from the 64-bit seed;
- next(): xoshiro256** (Blackman and Vigna 2018): result = rotl(s1 * 5, 7) * 9, then the state update;
- uniform u = (next() >> 11) * 2^-53 in [0, 1);
- normal: Box-Muller on u1 = 1 - u (in (0, 1]) and u2 = u (the next draw): r = sqrt(-2 ln u1),
  th = 2 pi u2; returns r cos(th) and keeps r sin(th) for the following call.
The Box-Muller spare is part of the state: a sequence of calls gives the same numbers however it is
split (standard_normal(3) twice == standard_normal(6)). math.log / sqrt / sin / cos are the C
library's functions, as in the FMU, so the values are bit-identical on the same platform.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError

_MASK = (1 << 64) - 1
_TWO_PI = 2.0 * 3.14159265358979323846
_INV_2_53 = 1.0 / 9007199254740992.0


def _rotl(x: int, k: int) -> int:
    return ((x << k) | (x >> (64 - k))) & _MASK


def splitmix64(x: int) -> tuple[int, int]:
    """One splitmix64 step: (new state, output)."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return x, z ^ (z >> 31)


class PlantRNG:
    """xoshiro256** + Box-Muller, the plant FMU's generator (see the module docstring)."""

    def __init__(self, seed: int):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= _MASK:
            raise ConfigError("PlantRNG", "seed", "an integer in [0, 2^64)", seed)
        x = int(seed)
        s = []
        for _ in range(4):
            x, z = splitmix64(x)
            s.append(z)
        self._s = s
        self._spare: float | None = None

    def next_u64(self) -> int:
        s0, s1, s2, s3 = self._s
        result = (_rotl((s1 * 5) & _MASK, 7) * 9) & _MASK
        t = (s1 << 17) & _MASK
        s2 ^= s0
        s3 ^= s1
        s1 ^= s2
        s0 ^= s3
        s2 ^= t
        s3 = _rotl(s3, 45)
        self._s = [s0, s1, s2, s3]
        return result

    def normal(self) -> float:
        if self._spare is not None:
            v, self._spare = self._spare, None
            return v
        u1 = 1.0 - (self.next_u64() >> 11) * _INV_2_53
        u2 = (self.next_u64() >> 11) * _INV_2_53
        rad, th = math.sqrt(-2.0 * math.log(u1)), _TWO_PI * u2
        self._spare = rad * math.sin(th)
        return rad * math.cos(th)

    def standard_normal(self, n: int) -> np.ndarray:
        """(n,) standard normals, as n successive calls of the FMU's rng_normal()."""
        return np.array([self.normal() for _ in range(int(n))], dtype=float)
