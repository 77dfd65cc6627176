"""Thin PyTorch learners on the surrogate agent-environment interface; ``saei`` never imports them.

:class:`agents.psadpg.PSADPG` (DDPG on ``saei.SurrogateProbabilityEnv`` with a softmax
actor, Wang & Jing's Algorithm 1) and :class:`agents.dqn.DQN` (the baseline, same torso
and defaults) share one training loop, replay, networks and CLI (:mod:`agents.train`).

Example:
    >>> from agents.config import make_config
    >>> make_config("psadpg").env_id
    'Acrobot-v1'
"""
