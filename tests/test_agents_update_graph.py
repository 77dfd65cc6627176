"""The update written once: eager and compiled agree, seeds stay apart, old checkpoints resume."""

import numpy as np
import pytest
import torch

from agents.base import make_agent
from agents.config import make_config
from agents.envs import make_task_env
from agents.loop import compiled_update
from agents.replay import Batch

ENV = make_task_env("CartPole-v1")
#: Learner options that change the update's graph, on tiny networks (clipping at 0.1 is active).
CASES = {
    "dqn double dueling clipped": ("dqn", {"double": True, "dueling": True, "grad_clip": 0.1}),
    "psadpg icl twin alpha-auto": (
        "psadpg",
        {"store": "interpolated", "twin_critics": True, "ent_coef": "auto", "loss": "huber"},
    ),
    "psadpg expected probs alpha-fixed rmsprop": (
        "psadpg",
        {"critic": "expected", "store": "probs", "ent_coef": "0.1", "optimizer": "rmsprop"},
    ),
}


def _agent(case, seeds):
    algo, options = CASES[case]
    return make_agent(algo, make_config(algo, hidden=8, lr=1e-2, **options), seeds, ENV)


def _batches(agent, n, size=16, seed=0):
    """``n`` random minibatches for ``agent``: every seed sees the same transitions."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        obs, next_obs = (
            torch.from_numpy(rng.normal(size=(size, 4)).astype(np.float32)) for _ in "on"
        )
        actions = rng.integers(2, size=size)
        if agent.algo == "dqn":
            action = torch.from_numpy(actions)
        else:
            probs = rng.dirichlet(np.ones(2), size=size).astype(np.float32)
            action = torch.from_numpy(agent.stored_action(actions, probs))
        reward = torch.from_numpy(rng.normal(size=size).astype(np.float32))
        terminated = torch.from_numpy((rng.random(size) < 0.2).astype(np.float32))
        discount = torch.full((size,), 0.99)
        fields = obs, action, reward, next_obs, terminated, discount
        out.append(Batch(*(f.unsqueeze(0).expand(agent.k, *f.shape) for f in fields)))
    return out


def _params(agent):
    return {
        f"{m}.{n}": p.detach().clone()
        for m, mod in agent.modules.items()
        for n, p in mod.named_parameters()
    }


@pytest.mark.parametrize("case", CASES)
def test_a_seed_updated_in_a_batch_moves_as_the_seed_alone(case):
    pair, alone = _agent(case, [3, 5]), _agent(case, [5])
    for b_pair, b_alone in zip(_batches(pair, 3), _batches(alone, 3), strict=True):
        out_pair, out_alone = pair.update(b_pair), alone.update(b_alone)
        assert out_pair.keys() == out_alone.keys()
        for name, value in out_pair.items():
            torch.testing.assert_close(value[1:], out_alone[name], rtol=1e-5, atol=1e-6)
        assert not torch.allclose(out_pair["loss"][0], out_pair["loss"][1])
    together, apart = _params(pair), _params(alone)
    for name, value in together.items():
        torch.testing.assert_close(value[1:], apart[name], rtol=1e-5, atol=1e-6)


def test_a_checkpoint_from_before_the_first_update_resumes():
    """Checkpoints written before the first update by earlier code hold no optimiser state."""
    case = "psadpg icl twin alpha-auto"
    fresh, resumed = _agent(case, [0, 1]), _agent(case, [0, 1])
    states = [fresh.state_dict(k) for k in range(2)]
    old = [
        {**s, "optimizers": {n: {**o, "state": {}} for n, o in s["optimizers"].items()}}
        for s in states
    ]
    resumed.load_state_dicts(old)
    for batch in _batches(fresh, 2):
        a, b = fresh.update(batch), resumed.update(batch)
        assert all(torch.equal(a[name], b[name]) for name in a)
    assert fresh.state_dict(1)["optimizers"].keys() == {"actor", "critic", "alpha"}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["dqn double dueling clipped", "psadpg icl twin alpha-auto"])
def test_the_compiled_update_agrees_with_the_eager_one_and_resumes_bit_for_bit(case):
    """``--compile update``: one graph, the eager function's results to float tolerance."""
    eager, compiled = _agent(case, [0, 1]), _agent(case, [0, 1])
    update = compiled_update(compiled, "update")
    batches = _batches(eager, 4)
    for batch in batches[:3]:
        a, b = eager.update(batch), update(batch)
        for name in a:
            torch.testing.assert_close(b[name], a[name], rtol=1e-4, atol=1e-5)
    for name, value in _params(eager).items():
        torch.testing.assert_close(_params(compiled)[name], value, rtol=1e-4, atol=1e-5)
    # resume: the state saved before an update, restored, gives that update again exactly
    saved = [compiled.state_dict(k) for k in range(2)]
    first = update(batches[3])
    compiled.load_state_dicts(saved)
    again = update(batches[3])
    assert all(torch.equal(first[name], again[name]) for name in first)
