"""Why a learner falls short: its critic against Monte-Carlo returns, its gradient norms.

Plays held-out episodes of each ``psadpg`` or ``dqn`` run, or SB3 TD3 / DDPG / SAC run of
``benchmarks/minatar_sb3.py`` (seeds from its evaluation seed + 50000), with the policy its
critic values (PSADPG a ~ mu(s), DQN greedy, TD3 a ~ its actor's p(s) without the exploration
noise, SAC a ~ pi(s)), and compares the critic's value on every state (PSADPG Q(s, mu(s)),
twin: the minimum; DQN max_a q; SB3 the minimum of its twin Q(s, a)) with the return that
followed (:func:`soft_returns`; SAC's soft target adds -alpha log pi(a|s)). The actor-critic
runs add the norms of the actor's gradient and of dQ/dp along the simplex, and the entropy of
the vector the env samples from (without TD3's exploration noise).

    python benchmarks/critic_diagnosis.py \\
        runs/minatar/psadpg-exp-ent0.6/psadpg-MinAtar-Breakout-v1-seed*
    python benchmarks/critic_diagnosis.py \\
        runs/minatar/sb3-td3-simplex-ent/sb3-td3-simplex-ent-MinAtar-Breakout-v1-seed*
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

import saei
from agents.checkpoint import CheckpointError
from agents.dqn import DQN
from agents.envs import make_task_env
from agents.evaluate import default_seed, load_run
from agents.psadpg import NEAR_GREEDY, PSADPG, entropy
from benchmarks.runner import at_least_one
from saei.evaluation import Episodes, run_episodes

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


@dataclasses.dataclass
class Playback:
    """A run's held-out episodes and what its critic says of every state they visited."""

    env: StepLog  # its rewards and terminations, step by step
    played: Episodes
    value: np.ndarray  # the critic's value of each state under the policy played
    bonus: np.ndarray  # the target's bonus at each state (alpha H(mu(s)); 0 without one)
    gradients: dict[str, float]
    gamma: float
    n_step: int
    clip_rewards: bool


def diagnose(run_dir: Path, episodes: int, max_steps: int) -> dict[str, Any]:
    """The critic's error against Monte-Carlo returns and the gradient norms of one run."""
    sb3 = not (run_dir / "checkpoint.pt").exists() and any(run_dir.glob("rl_model_*_steps.zip"))
    run = (_play_sb3 if sb3 else _play_ours)(run_dir, episodes, max_steps)
    rewards = np.asarray(run.env.rewards)
    if run.clip_rewards:  # as training's gym.wrappers.ClipReward(env, -1, 1)
        rewards = np.clip(rewards, -1.0, 1.0)
    ends = np.cumsum(run.played.lengths)
    per = zip(np.split(rewards, ends[:-1]), np.split(run.bonus, ends[:-1]), ends, strict=True)
    returns = [
        soft_returns(r, b, run.env.terminated[e - 1], run.gamma, run.n_step) for r, b, e in per
    ]
    g, mask = (np.concatenate(x) for x in zip(*returns, strict=True))
    if mask.sum() < 2:
        raise ValueError(
            f"{run_dir}: {int(mask.sum())} states with a finished return (episodes that do not "
            "terminate lose their last 3 / (1 - gamma) steps, all with gamma = 1); "
            "raise --max-steps or --episodes"
        )
    q, mc = run.value[mask], g[mask]
    error = q - mc
    out = {"run": str(run_dir), "states": int(mask.sum()), "episode_returns": run.played.returns}
    out |= {"episode_lengths": run.played.lengths, "mean_q": float(q.mean())}
    out |= {"mean_mc_return": float(mc.mean()), "bias": float(error.mean())}
    out |= {
        "rmse": float(np.sqrt((error**2).mean())),
        "correlation": float(np.corrcoef(q, mc)[0, 1]),
    }
    return out | run.gradients


def _play(
    env: gym.Env[Any, Any], policy: Any, seed: int, episodes: int, max_steps: int
) -> tuple[StepLog, Episodes, np.ndarray]:
    """``episodes`` of ``policy`` from reset seed ``seed`` on; the env's log, the episodes and
    every observation acted on, stacked."""
    log, seen = StepLog(env), []

    def act(obs: Any, info: Any) -> Any:
        seen.append(np.asarray(obs))
        return policy(obs)

    played = run_episodes(log, act, episodes, seed=seed, max_steps=max_steps)
    return log, played, np.stack(seen)


def _play_ours(run_dir: Path, episodes: int, max_steps: int) -> Playback:
    agent, ckpt, task_env = load_run(run_dir)
    cfg = ckpt["config"]
    mode = "sample" if isinstance(agent, PSADPG) else "greedy"  # the policy the critic values
    seed = default_seed(cfg.seed, episodes) + HELD_OUT_OFFSET
    env, played, seen = _play(
        agent.wrap_env(task_env, sampling=mode),
        agent.eval_policy(mode, seed=0),
        seed,
        episodes,
        max_steps,
    )
    obs = torch.from_numpy(seen).unsqueeze(0)  # (1, steps, ...)
    if isinstance(agent, PSADPG):
        value, bonus, gradients = _psadpg(agent, obs)
    else:
        assert isinstance(agent, DQN), f"{agent.algo}: only psadpg and dqn runs are diagnosed"
        with torch.no_grad():
            value = agent.q(obs).max(-1).values[0].numpy()
        bonus, gradients = np.zeros_like(value), {}
    return Playback(env, played, value, bonus, gradients, cfg.gamma, cfg.n_step, cfg.clip_rewards)


def _play_sb3(run_dir: Path, episodes: int, max_steps: int) -> Playback:
    """An SB3 TD3, DDPG or SAC run of ``benchmarks/minatar_sb3.py`` at its newest checkpoint."""
    import stable_baselines3  # only SB3's runs need it

    from benchmarks import minatar_sb3

    summary_file = run_dir / "summary.json"
    if not summary_file.is_file():
        raise ValueError(f"{run_dir}: an SB3 run without summary.json (not trained to its end)")
    summary = json.loads(summary_file.read_text())
    if summary["algo"] not in ("TD3", "DDPG", "SAC"):
        raise ValueError(
            f"{run_dir}: {summary['algo']} runs are not diagnosed (SB3's TD3, DDPG and SAC "
            "through the surrogate are)"
        )
    model_file, _ = minatar_sb3.checkpoint_files(run_dir, minatar_sb3.saved_steps(run_dir)[0])
    model = getattr(stable_baselines3, summary["algo"]).load(model_file, device="cpu")
    sac = summary["algo"] == "SAC"
    played_actions, log_probs = [], []

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = model.policy.obs_to_tensor(obs)[0]
            scaled, log_prob = model.actor.action_log_prob(x) if sac else (model.actor(x), 0.0)
        played_actions.append(scaled[0])
        log_probs.append(float(log_prob))
        return np.asarray(model.policy.unscale_action(scaled.numpy())[0])

    seed = default_seed(summary["seed"], episodes) + HELD_OUT_OFFSET
    env, played, seen = _play(
        saei.SurrogateProbabilityEnv(make_task_env(summary["env_id"])),  # samples, as training
        act,
        seed,
        episodes,
        max_steps,
    )
    obs, actions = model.policy.obs_to_tensor(seen)[0], torch.stack(played_actions)
    value, gradients = _sb3_critic(model, obs, actions)
    bonus = -_sac_alpha(model) * np.asarray(log_probs)  # SAC's soft target; TD3: 0
    return Playback(env, played, value, bonus, gradients, model.gamma, 1, False)


def _sac_alpha(model: Any) -> float:
    """SAC's entropy coefficient (learned or fixed); 0 for TD3 and DDPG."""
    if getattr(model, "log_ent_coef", None) is not None:
        return float(torch.exp(model.log_ent_coef.detach()))
    return float(getattr(model, "ent_coef_tensor", 0.0))


def _sb3_critic(
    model: Any, obs: torch.Tensor, actions: torch.Tensor
) -> tuple[np.ndarray, dict[str, float]]:
    """An SB3 actor-critic's value of the (scaled) ``actions`` played on ``obs``: the minimum
    over its critics, as its target takes. The norms of the actor loss's gradient (SB3's:
    TD3 -Q1(s, actor(s)), with the policy's entropy bonus where it has one; SAC
    alpha log pi(a|s) - min Q(s, a), a ~ pi(s)) and of dQ1/dp's simplex part at the played
    vectors, and their entropy."""
    actor, critic = model.actor, model.critic
    with torch.no_grad():
        value = torch.cat(critic(obs, actions), dim=1).min(dim=1).values
    if hasattr(actor, "action_log_prob"):  # SAC
        actions_pi, log_prob = actor.action_log_prob(obs)
        q_pi = torch.cat(critic(obs, actions_pi), dim=1).min(dim=1).values
        loss = (_sac_alpha(model) * log_prob - q_pi).mean()
    else:
        loss = -critic.q1_forward(obs, actor(obs)).mean()
    grads = torch.autograd.grad(loss, list(actor.parameters()))
    unit = (actions + 1.0) / 2.0  # the env's Box(0, 1) action, normalised as the env does
    probs = (unit / unit.sum(-1, keepdim=True)).requires_grad_()
    dq_dp = torch.autograd.grad(critic(obs, 2.0 * probs - 1.0)[0].sum(), probs)[0]
    return value.numpy(), _actor_stats(grads, dq_dp, probs.detach())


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
    stats = _actor_stats(grads, dq_dp, probs[0].detach())
    return value[0].detach().numpy(), (alpha * h[0]).detach().numpy(), stats


def _actor_stats(
    grads: tuple[torch.Tensor, ...], dq_dp: torch.Tensor, probs: torch.Tensor
) -> dict[str, float]:
    """The actor loss's gradient norm, the mean norm of dQ/dp's simplex part, and the policy's
    mean entropy and fraction of near-greedy states (``probs``: one row per state)."""
    tangent = dq_dp - dq_dp.mean(-1, keepdim=True)  # the simplex's directions sum to 0
    norm = torch.linalg.vector_norm(torch.cat([g.flatten() for g in grads]))
    stats = {"actor_grad_norm": float(norm)}
    stats |= {"dq_dp_tangent_norm": float(tangent.norm(dim=-1).mean())}
    stats |= {"policy_entropy": float(entropy(probs).mean())}
    stats |= {"near_greedy_frac": float((probs.max(-1).values > NEAR_GREEDY).float().mean())}
    return stats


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
