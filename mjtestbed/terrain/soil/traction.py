"""What the soil under it does to the vehicle: bogging, the pull it keeps, the extra resistance.

Read from a soil-aware analysis (``analysis.soil``) by the kinematic backend and the fuel burn
(guide: ``docs/soil.md``, "The vehicle on soil"). With the excess ``x = RCI - VCI1`` of a cell
and the NRMM curves of :mod:`mjtestbed.terrain.soil.nrmm`:

* **firm** where ``x >= x_firm``, the excess whose gradeability ``atan(D/W)`` reaches θ_max
  (the classes' rule): nothing changes there, the vehicle is the paper's;
* **bogged** where ``x < 0`` (RCI < VCI1): the vehicle cannot move;
* elsewhere the soil adds the motion resistance ``ΔR = R/W(x) - R/W(x_firm)`` (over weight)
  and keeps the pull ``D/W(x)``. The vehicle drives as on firm ground at the **equivalent
  grade** θ' that asks the same share of its pull reserve:
  ``tan θ' = tan θ_max · (tan θ + ΔR) / (D/W + ΔR)`` while ``tan θ + ΔR > 0``, else
  ``tan θ' = tan θ + ΔR``. So the grade that takes the soil's whole pull (``tan θ = D/W``)
  reads as θ_max on firm ground, and on the level ΔR reads as a grade, which slows it;
* the fuel burn adds ``ΔR / R/W(x_firm)`` (``burn_term``) to eq. 5's ``1 + θ/30``: the burn
  follows the work against the resistance, and eq. 5's flat term is the firm ground's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjtestbed.errors import TerrainError
from mjtestbed.terrain.soil.nrmm import (
    motion_resistance_coefficient,
    pull_coefficient,
    required_excess,
)


@njit(cache=True)
def equivalent_grade(grade_deg: float, extra: float, pull: float, firm_limit_deg: float) -> float:
    """The firm-ground grade, degrees, felt at ``grade_deg`` on a soft cell of extra resistance
    ``extra`` (``ΔR``) and pull ``pull`` (``D/W``), θ_max ``firm_limit_deg`` (the module's rule).

    Compiled (numba, no fast-math): :meth:`SoilTraction.equivalent_grade_deg` and the
    kinematic backend's kernel share it.
    """
    demand = math.tan(math.radians(grade_deg)) + extra
    if demand > 0.0:
        reserve = pull + extra
        demand *= math.tan(math.radians(firm_limit_deg)) / reserve
    return math.degrees(math.atan(demand))


@dataclass(frozen=True, eq=False)
class SoilTraction:
    """Per-cell traction figures of the vehicle on a soil-aware analysis.

    Attributes:
        rci: ``(rows, cols)`` float64 rating cone index, psi.
        vci1: the vehicle's one-pass VCI, psi.
        firm_limit_deg: θ_max, the gradeability on firm ground.
        firm_excess: ``x_firm``, psi; firm resistance ``R/W(x_firm)`` is ``firm_resistance``.
        soft: ``(rows, cols)`` bool, ``x < x_firm`` (where the soil changes anything).
        pull: ``(rows, cols)`` float64 ``D/W`` on the level (0 where bogged).
        extra_resistance: ``(rows, cols)`` float64 ``ΔR`` (0 on firm soil).
        burn_term: ``(rows, cols)`` float64 ``ΔR / R/W(x_firm)``, added to eq. 5's bracket.
    """

    rci: np.ndarray
    vci1: float
    firm_limit_deg: float
    firm_excess: float
    firm_resistance: float
    soft: np.ndarray
    pull: np.ndarray
    extra_resistance: np.ndarray
    burn_term: np.ndarray

    @classmethod
    def of(cls, analysis) -> SoilTraction | None:
        """The figures of ``analysis.soil``; None without a soil layer (the paper's terrain).

        Raises:
            TerrainError: ``analysis.soil`` is not a soil-aware analysis' ``SoilClasses``.
        """
        soil = getattr(analysis, "soil", None)
        if soil is None:
            return None
        if not hasattr(soil, "layer") or not hasattr(soil, "vehicle"):
            raise TerrainError(f"analysis.soil is a {type(soil).__name__}, not a SoilClasses")
        cpf = soil.vehicle.contact_pressure_psi
        vci1 = float(soil.vehicle.vci1)
        limit = float(soil.firm_limit_deg)
        rci = np.asarray(soil.layer.rci, np.float64)
        x = rci - vci1
        x_firm = float(required_excess(math.tan(math.radians(limit)), cpf))
        r_firm = float(motion_resistance_coefficient(x_firm))
        soft = x < x_firm
        extra = np.where(soft, motion_resistance_coefficient(x) - r_firm, 0.0)
        return cls(
            rci=rci,
            vci1=vci1,
            firm_limit_deg=limit,
            firm_excess=x_firm,
            firm_resistance=r_firm,
            soft=soft,
            pull=pull_coefficient(x, cpf),
            extra_resistance=extra,
            burn_term=extra / r_firm,
        )

    def bogged(self, r: int, c: int) -> bool:
        """RCI < VCI1 at cell ``(r, c)``: the soil cannot carry the vehicle one pass."""
        return bool(self.rci[r, c] < self.vci1)

    def excess_share(self, r: int, c: int) -> float:
        """``(RCI - VCI1) / x_firm`` at ``(r, c)``: 0 where the soil just carries the vehicle,
        1 and above on firm soil (the axis of the twin's soil calibration)."""
        return (float(self.rci[r, c]) - self.vci1) / self.firm_excess

    def gradeability_deg(self, r: int, c: int) -> float:
        """The classes' limit at ``(r, c)``: ``min(atan(D/W), θ_max)`` (0 where bogged)."""
        return min(math.degrees(math.atan(float(self.pull[r, c]))), self.firm_limit_deg)

    def equivalent_grade_deg(self, r: int, c: int, grade_deg: float) -> float:
        """The firm-ground grade the vehicle feels on cell ``(r, c)`` at ``grade_deg``.

        ``grade_deg`` itself on firm soil; see the module docstring for the soft-soil rule.
        """
        if not self.soft[r, c]:
            return grade_deg
        extra, pull = float(self.extra_resistance[r, c]), float(self.pull[r, c])
        return equivalent_grade(grade_deg, extra, pull, self.firm_limit_deg)

    def why_stopped(self, r: int, c: int, grade_deg: float) -> str | None:
        """Why soil stops a vehicle at ``(r, c)`` on ``grade_deg``: bogged, or too steep for
        this soil; None where the soil is not the reason."""
        rci = float(self.rci[r, c])
        if rci < self.vci1:
            return f"bogged: RCI {rci:.1f} < VCI1 {self.vci1:.2f} psi"
        limit = self.gradeability_deg(r, c)
        if self.soft[r, c] and grade_deg > limit:
            return (
                f"grade {grade_deg:.1f}° above the gradeability {limit:.1f}° on this soil "
                f"(RCI {rci:.1f} psi)"
            )
        return None

    def check_shape(self, shape: tuple[int, int]) -> None:
        """Raise TerrainError when the soil grid is not ``shape`` (the backend's terrain)."""
        if self.rci.shape != tuple(shape):
            raise TerrainError(
                f"analysis.soil shape {self.rci.shape} differs from the terrain {tuple(shape)}"
            )


__all__ = ["SoilTraction"]
