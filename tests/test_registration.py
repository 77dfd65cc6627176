"""saei.make, saei.make_vec and the saei/Surrogate* ids."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

import saei
from saei import SurrogateLogitEnv, SurrogateProbabilityEnv
from saei.vector import SurrogateLogitVectorEnv, SurrogateProbabilityVectorEnv


def test_make_splits_wrapper_options_from_env_kwargs():
    env = saei.make("FrozenLake-v1", is_slippery=False, normalization="project", sampling="greedy")
    assert isinstance(env, SurrogateProbabilityEnv)
    assert env.normalization == "project" and env.sampler.sampling == "greedy"
    assert env.unwrapped.spec.kwargs["is_slippery"] is False
    logits = saei.make("CartPole-v1", surrogate="logit", temperature=0.5, bound=2.0)
    assert isinstance(logits, SurrogateLogitEnv) and logits.temperature == 0.5


def test_make_refuses_unknown_surrogates_and_ids():
    with pytest.raises(ValueError, match="surrogate must be one of \\('probability', 'logit'\\)"):
        saei.make("CartPole-v1", surrogate="energy")
    with pytest.raises(gym.error.Error, match="NoSuchEnv"):
        saei.make("NoSuchEnv-v0")


def test_make_vec_samples_in_one_batch():
    envs = saei.make_vec("CartPole-v1", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, SurrogateProbabilityVectorEnv) and envs.num_envs == 3
    envs.reset(seed=0)
    assert envs.step(np.full((3, 2), 0.5))[-1]["task_action"].shape == (3,)
    logits = saei.make_vec("Acrobot-v1", num_envs=2, surrogate="logit")
    assert isinstance(logits, SurrogateLogitVectorEnv)
    envs.close()
    logits.close()


@pytest.mark.parametrize(
    ("num_envs", "error", "match"),
    [
        (0, ValueError, "num_envs must be >= 1, received 0"),
        (-1, ValueError, "num_envs must be >= 1, received -1"),
        (2.0, TypeError, "num_envs must be an int, received 2.0"),
        (True, TypeError, "num_envs must be an int, received True"),
    ],
)
def test_make_vec_refuses_bad_numbers_of_envs(num_envs, error, match):
    with pytest.raises(error, match=match):
        saei.make_vec("CartPole-v1", num_envs)


def test_make_vec_accepts_numpy_integers():
    envs = saei.make_vec("CartPole-v1", np.int64(2))
    assert envs.num_envs == 2
    envs.close()


def test_registered_ids_make_surrogate_envs_and_round_trip_their_spec():
    env = gym.make("saei/SurrogateCartPole-v1")
    assert isinstance(env, SurrogateProbabilityEnv)
    assert env.spec.max_episode_steps == 500
    remade = gym.make(EnvSpec.from_json(env.spec.to_json()))
    assert isinstance(remade, SurrogateProbabilityEnv)
    assert remade.spec == env.spec
    assert not isinstance(remade.env, SurrogateProbabilityEnv)  # wrapped once, not twice


def test_registered_ids_pass_kwargs_to_the_task_env():
    env = gym.make("saei/SurrogateFrozenLake-v1", is_slippery=False)
    assert env.unwrapped.spec.kwargs["is_slippery"] is False


def test_register_surrogate_for_other_envs_and_options():
    new_id = saei.register_surrogate("Acrobot-v1", surrogate="logit", temperature=2.0)
    assert new_id == "saei/SurrogateAcrobot-v1"
    env = gym.make(new_id)
    assert isinstance(env, SurrogateLogitEnv) and env.temperature == 2.0
    saei.register_surrogate("Acrobot-v1")
    assert isinstance(gym.make("saei/SurrogateAcrobot-v1"), SurrogateProbabilityEnv)
    with pytest.raises(TypeError, match="unknown probability wrapper options \\['temperature'\\]"):
        saei.register_surrogate("Acrobot-v1", temperature=2.0)


def test_surrogate_ids():
    assert saei.surrogate_id("ALE/Pong-v5") == "saei/SurrogatePong-v5"
    assert saei.surrogate_id("Custom") == "saei/SurrogateCustom"


def test_gymnasium_make_vec_on_a_surrogate_id_wraps_each_sub_env():
    envs = gym.make_vec("saei/SurrogateCartPole-v1", num_envs=2)
    assert envs.single_action_space == gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    envs.close()


def test_stable_baselines3_make_vec_env():
    from stable_baselines3.common.env_util import make_vec_env

    envs = make_vec_env("saei/SurrogateCartPole-v1", n_envs=2, seed=0)
    assert envs.action_space == gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    envs.reset()
    _, _, _, infos = envs.step(np.array([[0.2, 0.8], [1.0, 0.0]], dtype=np.float32))
    assert infos[1]["task_action"] == 0
    envs.close()


def test_register_surrogate_goes_through_gymnasium_register_and_its_warnings():
    saei.register_surrogate("CartPole-v1")
    with pytest.warns(UserWarning, match="Overriding environment saei/SurrogateCartPole-v1"):
        saei.register_surrogate("CartPole-v1", sampling="greedy")
    assert gym.spec("saei/SurrogateCartPole-v1").additional_wrappers[-1].kwargs == {
        "sampling": "greedy"
    }
    with pytest.warns(UserWarning, match="Overriding environment"):
        saei.register_surrogate("CartPole-v1")  # back to the defaults


def test_register_envs_leaves_registered_ids_alone(recwarn):
    saei.register_envs()
    assert not [w for w in recwarn if "Overriding" in str(w.message)]
