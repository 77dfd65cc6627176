"""Tabular MDPs and their surrogate view (see :mod:`saei.mdp.tabular`)."""

from saei.mdp.tabular import (
    PROBABILITY_ATOL,
    FactoredSurrogateMDP,
    FloatArray,
    IntArray,
    Solution,
    SurrogateMDP,
    TabularMDP,
    observation_map,
)

__all__ = [
    "PROBABILITY_ATOL",
    "FactoredSurrogateMDP",
    "FloatArray",
    "IntArray",
    "Solution",
    "SurrogateMDP",
    "TabularMDP",
    "observation_map",
]
