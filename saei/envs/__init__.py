"""Small envs with known answers: any tabular MDP, and Sutton & Barto's short corridor."""

from saei.envs.short_corridor import ShortCorridorEnv, short_corridor_mdp, short_corridor_value
from saei.envs.tabular import TabularEnv

__all__ = ["ShortCorridorEnv", "TabularEnv", "short_corridor_mdp", "short_corridor_value"]
