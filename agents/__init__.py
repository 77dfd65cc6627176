"""Thin PyTorch learners on the surrogate agent-environment interface.

``agents`` imports :mod:`saei`, never the reverse. Two algorithms share one
training loop (:mod:`agents.loop`), replay (:mod:`agents.replay`), networks
(:mod:`agents.networks`) and CLI (:mod:`agents.train`):

- :class:`agents.psadpg.PSADPG`: DDPG on ``saei.SurrogateProbabilityEnv`` with
  a softmax actor (Wang & Jing, Algorithm 1);
- :class:`agents.dqn.DQN`: the DQN baseline with the same torso and defaults.

Example:
    >>> from agents.config import make_config
    >>> make_config("psadpg").env_id
    'Acrobot-v1'
"""

__all__: list[str] = []
