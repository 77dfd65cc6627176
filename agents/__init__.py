"""Thin PyTorch learners on the surrogate interface; ``saei`` never imports them.

:class:`agents.psadpg.PSADPG` (Wang & Jing's Algorithm 1) and its baseline
:class:`agents.dqn.DQN` share one training loop, replay, networks and CLI (:mod:`agents.train`).
"""
