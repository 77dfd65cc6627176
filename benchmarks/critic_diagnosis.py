"""Why a learner falls short: its critic against Monte-Carlo returns, its gradient norms.

Plays held-out episodes of each ``psadpg`` or ``dqn`` run (seeds from its evaluation seed +
50000) with the policy its critic values (PSADPG a ~ mu(s), DQN greedy), and compares the
critic's value on every state (PSADPG Q(s, mu(s)), twin: the minimum; DQN max_a q) with the
return that followed (:func:`soft_returns`). PSADPG adds the norms of the actor's gradient
and of dQ/dp along the simplex, and mu(s)'s entropy.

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

from agents.checkpoint import CheckpointError
from agents.dqn import DQN
from agents.evaluate import default_seed, load_run
from agents.psadpg import NEAR_GREEDY, PSADPG, entropy
from benchmarks.runner import at_least_one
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

    G_t = sum_i gamma^i r_(t+i) + sum_(j>=1) gamma^(j k) bonus_(t+j k): the fixed point of
    the k-step target ``r + ... + gamma^k (Q'(s', mu'(s')) + alpha H(mu'(s')))``. When the
    episode did not terminate (a time limit, or cut here), the returns within
    ``3 / (1 - gamma)`` steps of its end (with gamma = 1, all) are unfinished.

    >>> g, done = soft_returns(np.ones(3), np.array([0.1, 0.2, 0.3]), True, 0.5, 1)
    >>> g.round(3).tolist(), done.tolist()  # G_0 = 1 + .5 (1.2) + .25 (1.3)
    ([1.925, 1.65, 1.0], [True, True, True])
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
    mode = "sample" if isinstance(agent, PSADPG) else "greedy"  # the policy the critic values
    env = StepLog(agent.wrap_env(task_env, sampling=mode))
    seen: list[np.ndarray] = []
    policy = agent.eval_policy(mode, seed=0)

    def act(obs: Any, info: Any) -> Any:
        seen.append(np.asarray(obs))
        return policy(obs)

    seed = default_seed(cfg.seed, episodes) + HELD_OUT_OFFSET
    played = run_episodes(env, act, episodes, seed=seed, max_steps=max_steps)
    obs = torch.from_numpy(np.stack(seen)).unsqueeze(0)  # (1, steps, ...)
    if isinstance(agent, PSADPG):
        value, bonus, gradients = _psadpg(agent, obs)
    else:
        assert isinstance(agent, DQN), f"{agent.algo}: only psadpg and dqn runs are diagnosed"
        with torch.no_grad():
            value = agent.q(obs).max(-1).values[0].numpy()
        bonus, gradients = np.zeros_like(value), {}
    rewards = np.asarray(env.rewards)
    if cfg.clip_rewards:  # as training's gym.wrappers.ClipReward(env, -1, 1)
        rewards = np.clip(rewards, -1.0, 1.0)
    ends = np.cumsum(played.lengths)
    per = zip(np.split(rewards, ends[:-1]), np.split(bonus, ends[:-1]), ends, strict=True)
    returns = [soft_returns(r, b, env.terminated[e - 1], cfg.gamma, cfg.n_step) for r, b, e in per]
    g, mask = (np.concatenate(x) for x in zip(*returns, strict=True))
    if mask.sum() < 2:
        raise ValueError(
            f"{run_dir}: {int(mask.sum())} states with a finished return (episodes that do not "
            "terminate lose their last 3 / (1 - gamma) steps, all with gamma = 1); "
            "raise --max-steps or --episodes"
        )
    q, mc = value[mask], g[mask]
    error = q - mc
    out = {"run": str(run_dir), "states": int(mask.sum()), "episode_returns": played.returns}
    out |= {"episode_lengths": played.lengths, "mean_q": float(q.mean())}
    out |= {"mean_mc_return": float(mc.mean()), "bias": float(error.mean())}
    out |= {
        "rmse": float(np.sqrt((error**2).mean())),
        "correlation": float(np.corrcoef(q, mc)[0, 1]),
    }
    return out | gradients


def _psadpg(agent: PSADPG, obs: torch.Tensor) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """The critic's value of mu on ``obs``, the entropy bonus alpha H(mu(s)), the norms of the
    actor loss's gradient and of dQ/dp's simplex part, and mu(s)'s entropy."""
    with torch.no_grad():
        features = agent.critic.encoder(obs)
    probs = agent.actor(features)
    q = agent.critic(features, probs)
    twin = agent.cfg.twin_critics
    head, value = (q[0], q.min(0).values) if twin else (q, q)  # the head the actor ascends
    h, alpha = entropy(probs), agent.alpha()[0]
    loss = -(head.mean() + (alpha * h).mean())
    grads = torch.autograd.grad(loss, list(agent.actor.parameters()), retain_graph=True)
    dq_dp = torch.autograd.grad(head.sum(), probs)[0][0]
    tangent = dq_dp - dq_dp.mean(-1, keepdim=True)  # the simplex's directions sum to 0
    norm = torch.linalg.vector_norm(torch.cat([g.flatten() for g in grads]))
    stats = {
        "actor_grad_norm": float(norm),
        "dq_dp_tangent_norm": float(tangent.norm(dim=-1).mean()),
    }
    stats |= {"policy_entropy": float(h.detach().mean())}
    stats |= {"near_greedy_frac": float((probs.max(-1).values > NEAR_GREEDY).float().mean())}
    return value[0].detach().numpy(), (alpha * h[0]).detach().numpy(), stats


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=at_least_one, default=10)
    parser.add_argument("--max-steps", type=at_least_one, default=5_000)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    if args.json and not args.json.parent.is_dir():
        parser.error(f"--json {args.json}: {args.json.parent} is not a directory")
    try:
        results = [diagnose(run, args.episodes, args.max_steps) for run in args.runs]
    except (CheckpointError, ValueError) as exc:
        print(f"critic_diagnosis: {exc}", file=sys.stderr)
        sys.exit(2)
    for r in results:
        line = f"{r['run']}: {r['states']} states, Q {r['mean_q']:.2f}"
        line += f" vs MC {r['mean_mc_return']:.2f} (bias {r['bias']:+.2f}, rmse {r['rmse']:.2f}"
        line += f", corr {r['correlation']:.2f})"
        if "actor_grad_norm" in r:
            line += f", actor grad {r['actor_grad_norm']:.3g}, dQ/dp {r['dq_dp_tangent_norm']:.3g}"
            line += f", H {r['policy_entropy']:.2f}, near greedy {r['near_greedy_frac']:.2f}"
        print(line)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
