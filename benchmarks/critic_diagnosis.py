"""Why a learner falls short: its critic against Monte-Carlo returns, its gradient norms.

For each run directory of ``saei-train psadpg`` or ``dqn``, plays
``--episodes`` held-out episodes (reset seeds from the run's evaluation seed +
50000, so neither training nor ``saei-eval`` saw them) with the policy the
critic values: PSADPG samples a ~ mu(s) through its surrogate env, DQN acts
greedily. On every visited state it compares the critic's value of that policy
(PSADPG Q(s, mu(s)), twin critics: the minimum; DQN max_a q(s, a)) with the
discounted return that followed (with the rewards clipped where training
clipped them), plus the soft value's entropy terms where the run learned
with an entropy bonus, as its k-step target adds them (see
:func:`soft_returns`). Episodes that did not terminate (a time limit, or
``--max-steps``) lose their last ``3 / (1 - gamma)`` states, their returns
being unfinished (with gamma = 1, all of them). PSADPG also reports, on
the same states, the norm of the actor's gradient (of its loss, entropy term
included) and of dQ/dp at mu(s) along the simplex (the part that can move mu),
and mu(s)'s entropy.

    python benchmarks/critic_diagnosis.py \\
        runs/minatar/psadpg-exp-ent0.6/psadpg-MinAtar-Breakout-v1-seed*
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.base import Agent
from agents.checkpoint import CheckpointError
from agents.dqn import DQN
from agents.evaluate import default_seed, load_run
from agents.psadpg import NEAR_GREEDY, PSADPG, entropy
from saei.evaluation import run_episodes

HELD_OUT_OFFSET = 50_000


class StepLog(gym.Wrapper[Any, Any, Any, Any]):
    """Keeps every step's reward and whether it terminated: :func:`run_episodes` keeps sums."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.rewards: list[float] = []
        self.terminated: list[bool] = []

    def step(self, action: Any) -> Any:
        out = super().step(action)
        self.rewards.append(float(out[1]))
        self.terminated.append(bool(out[2]))
        return out


def soft_returns(
    rewards: np.ndarray, bonus: np.ndarray, terminated: bool, gamma: float, n_step: int
) -> tuple[np.ndarray, np.ndarray]:
    """The returns one episode's critic learns toward, and which of them are finished.

    G_t = sum_i gamma^i r_(t+i) + sum_(j>=1) gamma^(j k) bonus_(t+j k): the
    fixed point of the k-step target ``r + ... + gamma^k (Q'(s', mu'(s')) +
    alpha H(mu'(s')))``, whose entropy term enters at each bootstrap state
    only. An episode that did not terminate (a time limit, or cut here) has
    unfinished returns near its end: those within ``3 / (1 - gamma)`` steps of
    it (with gamma = 1, all) are marked unfinished.

    Example:
        >>> g, done = soft_returns(np.ones(3), np.array([0.1, 0.2, 0.3]), True, 0.5, 1)
        >>> g.round(3).tolist(), done.tolist()  # G_0 = 1 + .5 (1.2) + .25 (1.3)
        ([1.925, 1.65, 1.0], [True, True, True])
        >>> soft_returns(np.ones(4), np.full(4, 1.0), True, 1.0, 2)[0].tolist()  # terms at t + 2
        [5.0, 4.0, 2.0, 1.0]
        >>> soft_returns(np.ones(4), np.zeros(4), False, 0.5, 1)[1].tolist()  # 3 / (1 - .5) = 6
        [False, False, False, False]
    """
    length = len(rewards)
    out = np.zeros(length)
    soft = np.zeros(length + n_step)
    running = 0.0
    for t in range(length - 1, -1, -1):
        running = rewards[t] + gamma * running
        if t + n_step < length:
            soft[t] = gamma**n_step * (bonus[t + n_step] + soft[t + n_step])
        out[t] = running + soft[t]
    horizon = round(3 / (1 - gamma)) if gamma < 1 else length
    finished = np.arange(length) < (length if terminated else length - horizon)
    return out, finished


def diagnose(run_dir: Path, episodes: int, max_steps: int) -> dict[str, Any]:
    """The critic's error against Monte-Carlo returns and the gradient norms of one run."""
    agent, ckpt, task_env = load_run(run_dir)
    cfg = ckpt["config"]
    is_psadpg = isinstance(agent, PSADPG)
    mode = "sample" if is_psadpg else "greedy"  # the policy the critic values
    env = StepLog(agent.wrap_env(task_env, sampling=mode))
    seen: list[np.ndarray] = []
    policy = agent.eval_policy(mode, seed=0)

    def act(obs: Any, info: Any) -> Any:
        seen.append(np.asarray(obs))
        return policy(obs)

    seed = default_seed(cfg.seed, episodes) + HELD_OUT_OFFSET
    played = run_episodes(env, act, episodes, seed=seed, max_steps=max_steps)
    obs = torch.from_numpy(np.stack(seen)).unsqueeze(0)  # (1, steps, ...)
    value, bonus = _values(agent, obs)
    rewards = np.asarray(env.rewards)
    if cfg.clip_rewards:  # as training's gym.wrappers.ClipReward(env, -1, 1)
        rewards = np.clip(rewards, -1.0, 1.0)
    targets, keep, start = [], [], 0
    for length in played.lengths:
        end = start + length
        g, done = soft_returns(
            rewards[start:end], bonus[start:end], env.terminated[end - 1], cfg.gamma, cfg.n_step
        )
        targets.append(g)
        keep.append(done)
        start = end
    g, mask = np.concatenate(targets), np.concatenate(keep)
    if mask.sum() < 2:
        raise ValueError(
            f"{run_dir}: {int(mask.sum())} states with a finished return (episodes that do not "
            "terminate lose their last 3 / (1 - gamma) steps, all with gamma = 1); "
            "raise --max-steps or --episodes"
        )
    error = value[mask] - g[mask]
    out: dict[str, Any] = {
        "run": str(run_dir),
        "states": int(mask.sum()),
        "episode_returns": played.returns,
        "episode_lengths": played.lengths,
        "mean_q": float(value[mask].mean()),
        "mean_mc_return": float(g[mask].mean()),
        "bias": float(error.mean()),
        "rmse": float(np.sqrt((error**2).mean())),
        "correlation": float(np.corrcoef(value[mask], g[mask])[0, 1]),
    }
    if isinstance(agent, PSADPG):
        out |= _actor_gradients(agent, obs)
    return out


def _values(agent: Agent, obs: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """The critic's value of the policy on ``obs`` and the entropy bonus alpha H(mu(s)) (DQN: 0)."""
    with torch.no_grad():
        if isinstance(agent, PSADPG):
            features = agent.critic.encoder(obs)
            probs = agent.actor(features)
            q = agent.critic(features, probs)
            value = (q.min(0).values if agent.cfg.twin_critics else q)[0]
            return value.numpy(), (agent.alpha()[0] * entropy(probs[0])).numpy()
        assert isinstance(agent, DQN), f"{agent.algo}: only psadpg and dqn runs are diagnosed"
        q_max = agent.q(obs).max(-1).values[0].numpy()
        return q_max, np.zeros_like(q_max)


def _actor_gradients(agent: PSADPG, obs: torch.Tensor) -> dict[str, float]:
    """Norms of the actor loss's gradient and of dQ/dp's simplex part, mu(s)'s entropy."""
    with torch.no_grad():
        features = agent.critic.encoder(obs)
    probs = agent.actor(features)
    q = agent.critic(features, probs)
    q = q[0] if agent.cfg.twin_critics else q  # the head the actor ascends
    h = entropy(probs)
    loss = -(q.mean() + (agent.alpha()[0] * h).mean())
    grads = torch.autograd.grad(loss, [p for p in agent.actor.parameters()], retain_graph=True)
    dq_dp = torch.autograd.grad(q.sum(), probs)[0][0]
    tangent = dq_dp - dq_dp.mean(-1, keepdim=True)  # the simplex's directions sum to 0
    return {
        "actor_grad_norm": float(torch.linalg.vector_norm(torch.cat([g.flatten() for g in grads]))),
        "dq_dp_tangent_norm": float(tangent.norm(dim=-1).mean()),
        "policy_entropy": float(h.detach().mean()),
        "near_greedy_frac": float((probs.max(-1).values > NEAR_GREEDY).float().mean()),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=5_000)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    for flag in ("episodes", "max_steps"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    if args.json and not args.json.parent.is_dir():
        parser.error(f"--json {args.json}: {args.json.parent} is not a directory")
    try:
        results = [diagnose(run, args.episodes, args.max_steps) for run in args.runs]
    except (CheckpointError, ValueError) as exc:
        print(f"critic_diagnosis: {exc}", file=sys.stderr)
        sys.exit(2)
    for r in results:
        print(
            f"{r['run']}: {r['states']} states, Q {r['mean_q']:.2f} vs MC {r['mean_mc_return']:.2f}"
            f" (bias {r['bias']:+.2f}, rmse {r['rmse']:.2f}, corr {r['correlation']:.2f})"
            + (
                f", actor grad {r['actor_grad_norm']:.3g}, dQ/dp {r['dq_dp_tangent_norm']:.3g},"
                f" H {r['policy_entropy']:.2f}, near greedy {r['near_greedy_frac']:.2f}"
                if "actor_grad_norm" in r
                else ""
            )
        )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
