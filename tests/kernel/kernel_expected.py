"""Expected values the kernel tests share, written down once (not read from the code under test)."""

from __future__ import annotations

EPISODE_SUMMARY_KEYS = (
    "outcome",
    "ticks",
    "fuel_on_arrival_pct",
    "distance_m",
    "service",
    "hull_collisions",
    "mean_slip",
    "seed",
    "config_hash",
)
"""The episode summary keys the issue asks for, in the order ``episode run --json`` prints them."""
