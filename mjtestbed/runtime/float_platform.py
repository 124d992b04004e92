"""The CPU family as far as floating-point results go.

MuJoCo's arithmetic differs in the last bits between CPU families with the same wheels: an
episode written on an Intel AVX-512 machine moved its burn_total_pct by 6e-9 (relative) from
tick 12 on an AMD EPYC with AVX2. Byte-identical results are a property of one family; results
pinned exactly (fixtures, digests) name the family they hold for with :func:`float_platform`.
"""

from __future__ import annotations

import platform
from pathlib import Path

_SIMD = ("avx512f", "avx2", "sse4_2")  # the widest first


def float_platform() -> str:
    """``machine/simd``: the machine (``x86_64``, ``aarch64``) and its widest SIMD extension
    (``avx512f``, ``avx2``, ``sse4_2``, or ``base``); the machine alone where the CPU's flags
    cannot be read."""
    machine = platform.machine()
    try:
        flags = set(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        return machine
    return f"{machine}/{next((f for f in _SIMD if f in flags), 'base')}"
