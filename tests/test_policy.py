"""TaskPolicy: deploying a surrogate policy on the task env."""

import gymnasium as gym
import numpy as np
import pytest

import saei
from saei import TaskPolicy
from tests.helpers import ALPHA, TAXI_ID, GridMultiDiscreteEnv, chi_square_pvalue


def test_greedy_and_sampled_task_actions():
    probs = np.array([0.2, 0.8])
    greedy = TaskPolicy(lambda obs: probs, sampling="greedy")
    assert greedy(np.zeros(4)) == 1
    sampled = TaskPolicy(lambda obs: probs, seed=0)
    counts = np.bincount([sampled(None) for _ in range(5000)], minlength=2)
    assert chi_square_pvalue(counts, probs) > ALPHA


def test_seeded_policies_repeat_themselves():
    a = TaskPolicy(lambda obs: np.full(3, 1 / 3), seed=4)
    b = TaskPolicy(lambda obs: np.full(3, 1 / 3), seed=4)
    assert [a(None) for _ in range(50)] == [b(None) for _ in range(50)]
    a.reseed(4)
    b.reseed(4)
    assert [a(None) for _ in range(50)] == [b(None) for _ in range(50)]


class PredictOnly:
    """A Stable-Baselines3 style model: ``predict(obs, deterministic) -> (action, state)``."""

    def predict(self, obs, deterministic=False):
        assert deterministic
        return np.array([0.0, 1.0, 0.0], dtype=np.float32), None


def test_objects_with_predict_are_used_deterministically():
    assert TaskPolicy(PredictOnly(), sampling="greedy")(np.zeros(2)) == 1


def test_the_trained_on_surrogate_env_fixes_the_map_and_the_layout():
    logit_env = saei.SurrogateLogitEnv(gym.make("CartPole-v1"))
    policy = TaskPolicy(lambda obs: np.array([0.0, np.log(3.0)]), env=logit_env)
    np.testing.assert_allclose(policy.probabilities(None), [0.25, 0.75])
    multi = saei.SurrogateProbabilityEnv(GridMultiDiscreteEnv())
    policy = TaskPolicy(lambda obs: np.array([0, 0, 1, 1, 0.0]), sampling="greedy", env=multi)
    np.testing.assert_array_equal(policy(None), [1, 0])
    task = TaskPolicy(
        lambda obs: np.array([0, 0, 1, 1, 0.0]), sampling="greedy", env=GridMultiDiscreteEnv()
    )
    np.testing.assert_array_equal(task(None), [1, 0])


def test_action_masks_at_deployment():
    env = gym.make(TAXI_ID)
    _, info = env.reset(seed=0)
    policy = TaskPolicy(lambda obs: np.ones(6), seed=0, env=env)
    assert all(info["action_mask"][policy(0, info["action_mask"])] for _ in range(50))


def test_a_surrogate_policy_runs_on_the_raw_task_env():
    env = gym.make("CartPole-v1")
    policy = TaskPolicy(lambda obs: np.eye(2)[int(obs[2] + obs[3] > 0)])
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(500):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        if terminated or truncated:
            break
    assert total > 200  # the angle-and-velocity rule balances; random play scores about 22


def test_bad_policies_and_outputs_are_refused():
    with pytest.raises(TypeError, match="must be callable or have a .predict method, received 3"):
        TaskPolicy(3)
    with pytest.raises(ValueError, match="sampling must be one of \\('sample', 'greedy'\\)"):
        TaskPolicy(lambda obs: obs, sampling="max")
    with pytest.raises(ValueError, match="non-empty 1-D vector, received 0.5"):
        TaskPolicy(lambda obs: 0.5)(None)
    with pytest.raises(ValueError, match="must be finite"):
        TaskPolicy(lambda obs: np.array([np.nan, 1.0]))(None)


@pytest.mark.parametrize(
    ("seed", "error", "message"),
    [
        (-1, ValueError, "seed must be an int >= 0 or None, received -1"),
        (1.5, TypeError, "seed must be an int or None, received 1.5"),
        (True, TypeError, "seed must be an int or None, received True"),
    ],
)
def test_bad_seeds_are_refused_at_construction_and_reseed(seed, error, message):
    with pytest.raises(error, match=f"^{message}$"):
        TaskPolicy(lambda obs: np.full(2, 0.5), seed=seed)
    policy = TaskPolicy(lambda obs: np.full(2, 0.5), seed=0)
    with pytest.raises(error, match=f"^{message}$"):
        policy.reseed(seed)


def test_sampler_of_finds_the_surrogate_wrapper_through_other_wrappers():
    from saei.wrappers import sampler_of

    env = gym.wrappers.RecordEpisodeStatistics(saei.SurrogateLogitEnv(gym.make("Acrobot-v1")))
    assert sampler_of(env) is env.env.sampler
    assert sampler_of(gym.make("Acrobot-v1")) is None and sampler_of(None) is None


def test_no_module_imports_private_names_of_another():
    import ast
    from pathlib import Path

    for path in Path(saei.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("saei"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{path.name} imports {private} from {node.module}"
