"""Fuel outside the vehicles' tanks: depot stocks and tanker cargo, moved without loss.

Every amount is in % of one vehicle tank (the unit of ``fuel_pct``). A :class:`FuelStores`
holds the depots' stock and the tankers' cargo; fuel leaves a store only into another store or
a tank, at the pump's rate, never below 0 or above a capacity, and the ledger counts what was
transferred and what was lost (cargo of a tanker that is destroyed). With the tanks' contents
and their burn, the ledger closes: start total = end total + burnt + lost
(:func:`fuel_balance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mjtestbed.errors import ConfigError


@dataclass
class Store:
    """One store: a depot (``kind="depot"``) or a tanker's cargo (``kind="cargo"``)."""

    id: str
    kind: str
    amount_pct: float
    capacity_pct: float = math.inf
    rate_pct_per_s: float = math.inf

    def room(self) -> float:
        """How much more it holds, %."""
        return self.capacity_pct - self.amount_pct


@dataclass
class FuelStores:
    """Depot stocks and tanker cargo of one world, and the ledger of what moved."""

    stores: dict[str, Store] = field(default_factory=dict)
    transferred_pct: float = 0.0
    lost_pct: float = 0.0

    def add(self, store: Store) -> None:
        """Register a store.

        Raises:
            ConfigError: its id is taken, or its amount is outside [0, capacity].
        """
        if store.id in self.stores:
            raise ConfigError(f"store id {store.id!r} is taken")
        if not (0.0 <= store.amount_pct <= store.capacity_pct):
            raise ConfigError(
                f"store {store.id!r}: amount_pct={store.amount_pct} is outside "
                f"[0, {store.capacity_pct}]"
            )
        self.stores[store.id] = store

    def amount(self, store_id: str) -> float:
        """What a store holds now, %."""
        return self.stores[store_id].amount_pct

    def total(self) -> float:
        """Everything the stores hold, %."""
        return math.fsum(s.amount_pct for s in self.stores.values())

    def move(self, source: str, target: str, want_pct: float, dt_s: float) -> float:
        """Move up to ``want_pct`` from one store to another in ``dt_s`` (the slower pump of
        the two sets the rate); returns what moved."""
        a, b = self.stores[source], self.stores[target]
        rate = min(a.rate_pct_per_s, b.rate_pct_per_s) * dt_s
        amount = max(0.0, min(want_pct, rate, a.amount_pct, b.room()))
        a.amount_pct -= amount
        b.amount_pct += amount
        self.transferred_pct += amount
        return amount

    def draw(self, source: str, want_pct: float, dt_s: float, rate_pct_per_s: float) -> float:
        """Take up to ``want_pct`` out of a store for a tank, at the slower of its pump and
        ``rate_pct_per_s``; returns what was taken (the caller pours it into the tank and gives
        back what did not fit with :meth:`put_back`)."""
        a = self.stores[source]
        amount = max(0.0, min(want_pct, min(a.rate_pct_per_s, rate_pct_per_s) * dt_s, a.amount_pct))
        a.amount_pct -= amount
        self.transferred_pct += amount
        return amount

    def put_back(self, source: str, amount_pct: float) -> None:
        """Return fuel that :meth:`draw` took but no tank could hold."""
        self.stores[source].amount_pct += amount_pct
        self.transferred_pct -= amount_pct

    def lose(self, store_id: str) -> float:
        """Empty a store that was destroyed; returns what was lost."""
        s = self.stores[store_id]
        lost, s.amount_pct = s.amount_pct, 0.0
        self.lost_pct += lost
        return lost


def fuel_balance(
    start_pct: float, burnt_pct: float, stores: FuelStores, tanks_pct: float
) -> dict[str, float]:
    """The episode's fuel ledger: what there was, what burnt, moved and was lost, what is left.

    Args:
        start_pct: tanks, cargo and depot stock at tick 0, %.
        burnt_pct: the sum of every vehicle's burn, %.
        stores: the world's stores now.
        tanks_pct: every vehicle's tank now, %.

    Returns:
        ``{"start_pct", "burnt_pct", "transferred_pct", "lost_pct", "end_pct", "residual_pct"}``
        (residual = start - burnt - lost - end: zero up to rounding).
    """
    end = tanks_pct + stores.total()
    return {
        "start_pct": start_pct,
        "burnt_pct": burnt_pct,
        "transferred_pct": stores.transferred_pct,
        "lost_pct": stores.lost_pct,
        "end_pct": end,
        "residual_pct": start_pct - burnt_pct - stores.lost_pct - end,
    }
