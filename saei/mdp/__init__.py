"""Tabular MDPs solved exactly, and their probability surrogates.

:mod:`saei.mdp.tabular` holds the task MDP (:class:`TabularMDP`: exact
evaluation, value and policy iteration), :mod:`saei.mdp.surrogate` its
surrogate (:class:`SurrogateMDP`), and :mod:`saei.mdp.factored` the surrogate
of a ``MultiDiscrete`` task (:class:`FactoredSurrogateMDP`). All names are
importable from ``saei.mdp``.
"""

from saei.mdp._chain import Solution
from saei.mdp._checks import PROBABILITY_ATOL, FloatArray, IntArray
from saei.mdp.factored import FactoredSurrogateMDP
from saei.mdp.surrogate import SurrogateMDP, observation_map
from saei.mdp.tabular import TabularMDP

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
