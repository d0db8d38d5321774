"""The paper's reference numbers (Nielsen et al., validation of multibody modelling), defined
once: the comparison, the summary and the report import them from here."""

from __future__ import annotations

from collections.abc import Mapping

PAPER_TABLE_II: tuple[float, ...] = (0.002, 0.0042, 0.0038, 0.0154, 0.0064)
"""Table II: MSE between simulation and data of the paper's five hydrostatic runs. The paper
states no unit; rad^2 is inferred (pipeline.compare.compare, ``primary``)."""

PAPER_TABLE_IV: Mapping[str, float] = {"K_L": 3.123e-2, "K_Q": 2.52e-4, "R2": 0.992}
"""Table IV: least-squares fit of eq. (34), K_L in N/us, K_Q in N/us^2, and its R^2."""

PAPER_TABLE_II_UNIT = "rad^2 (inferred: the paper states none; see pipeline.compare.compare)"
PAPER_TABLE_II_SOURCE = "Nielsen et al., Table II: Mean Square Error between simulation and data"
