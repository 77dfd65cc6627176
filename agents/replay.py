"""Replay buffers in NumPy: uniform, n-step, an Atari frame buffer, and one per seed.

:class:`SeedReplay` keeps one buffer per seed, each with its own seeded generator (the
seed's replay and samples are those of the seed trained alone), in host memory: only a
minibatch crosses to the device per update. The target of a transition is ``reward +
discount * (1 - terminated) * V(next_obs)``: a truncation keeps its bootstrap.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch


class Batch(NamedTuple):
    """A minibatch of transitions as torch tensors, ``(K, B, ...)`` from :class:`SeedReplay`."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    discount: torch.Tensor


def sample(buffer: ReplayBuffer | FrameReplayBuffer, batch_size: int) -> Batch:
    """A fresh minibatch of ``batch_size`` from one single-seed buffer (tests, examples).

    Example:
        >>> buf = ReplayBuffer(4, (2,), (), gamma=0.9, action_dtype=np.int64, seed=0)
        >>> buf.add(np.zeros(2), 1, 1.0, np.ones(2), False, False)
        >>> sample(buf, 3).action.tolist()
        [1, 1, 1]
    """
    return Batch(*(field[0] for field in SeedReplay([buffer], [buffer], batch_size).sample()))


class _ArrayStore:
    """What both buffers share: a ring of the arrays named in ``ARRAYS``, saved whole."""

    ARRAYS: tuple[str, ...] = ()

    def __init__(
        self,
        capacity: int,
        action_shape: tuple[int, ...],
        gamma: float,
        action_dtype: Any,
        seed: int | None,
    ) -> None:
        self.capacity, self.gamma = int(capacity), float(gamma)
        self.action = np.zeros((capacity, *action_shape), dtype=action_dtype)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.ptr = self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    @property
    def nbytes(self) -> int:
        """Bytes held by the stored arrays."""
        return sum(getattr(self, name).nbytes for name in self.ARRAYS)

    def _advance(self) -> None:
        self.ptr = self.ptr + 1 if self.ptr + 1 < self.capacity else 0
        self.size = min(self.size + 1, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to restore the buffer exactly (contents and RNG)."""
        arrays = {name: getattr(self, name)[: self.size].copy() for name in self.ARRAYS}
        return {"ptr": self.ptr, "size": self.size, "rng": self.rng.bit_generator.state, **arrays}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        n = int(state["size"])
        if n > self.capacity:
            raise ValueError(f"saved buffer holds {n} transitions, capacity is {self.capacity}")
        for name in self.ARRAYS:
            getattr(self, name)[:n] = state[name]
        self.ptr, self.size = int(state["ptr"]), n
        self.rng.bit_generator.state = state["rng"]


class ReplayBuffer(_ArrayStore):
    """Uniform replay of (obs, action, reward, next_obs, terminated, discount).

    Args:
        capacity: number of transitions kept (oldest overwritten first).
        action_shape: ``()`` for a DQN index, ``(n,)`` for a PSADPG vector.
        gamma: the default ``discount`` of :meth:`add` (a 1-step return).

    Example:
        >>> buf = ReplayBuffer(4, (2,), (), gamma=0.9, action_dtype=np.int64, seed=0)
        >>> for t in range(6):
        ...     buf.add(np.full(2, t), t % 2, 1.0, np.full(2, t + 1), False, False)
        >>> b = sample(buf, 3)
        >>> len(buf), b.obs.shape, [round(d, 6) for d in b.discount.tolist()]
        (4, torch.Size([3, 2]), [0.9, 0.9, 0.9])
    """

    ARRAYS = ("obs", "next_obs", "action", "reward", "terminated", "discount")

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...],
        action_shape: tuple[int, ...],
        gamma: float = 1.0,
        obs_dtype: Any = np.float32,
        action_dtype: Any = np.float32,
        seed: int | None = None,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        super().__init__(capacity, action_shape, gamma, action_dtype, seed)
        self.obs = np.zeros((capacity, *obs_shape), dtype=obs_dtype)
        self.next_obs = np.zeros((capacity, *obs_shape), dtype=obs_dtype)
        self.discount = np.zeros(capacity, dtype=np.float32)

    def add(
        self,
        obs: np.ndarray,
        action: Any,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
        discount: float | None = None,
    ) -> None:
        """Store one transition; ``discount`` defaults to gamma (a 1-step return)."""
        i = self.ptr
        self.obs[i], self.action[i], self.reward[i] = obs, action, reward
        self.next_obs[i], self.terminated[i] = next_obs, terminated
        self.discount[i] = self.gamma if discount is None else discount
        self._advance()

    def field_specs(self) -> dict[str, tuple[tuple[int, ...], Any]]:
        """Shape (of one transition) and dtype of each :class:`Batch` field."""
        return {
            name: (getattr(self, name).shape[1:], getattr(self, name).dtype)
            for name in Batch._fields
        }

    def sample_into(self, out: dict[str, np.ndarray]) -> None:
        """Fill ``out`` (arrays, leading axis the batch) with a uniform sample, with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=len(out["reward"]))
        for name, array in out.items():
            np.take(getattr(self, name), idx, axis=0, out=array)


class NStepWriter:
    """Turns 1-step transitions into n-step ones before they reach a buffer.

    Transition t is stored once rewards r_t..r_{t+n-1} are known, as
    (s_t, a_t, sum_k gamma**k r_{t+k}, s_{t+n}, terminated, gamma**n). At an
    episode end the rest are flushed with shorter returns, which bootstrap
    from the final observation unless the episode terminated.

    Example:
        >>> buf = ReplayBuffer(10, (1,), (), gamma=0.5, action_dtype=np.int64)
        >>> w = NStepWriter(buf, 2, 0.5)
        >>> w.add(np.zeros(1), 0, 1.0, np.ones(1), False, False)
        >>> w.add(np.ones(1), 0, 1.0, np.full(1, 2.0), False, False)
        >>> buf.reward[0], buf.discount[0], buf.next_obs[0, 0]
        (np.float32(1.5), np.float32(0.25), np.float32(2.0))
    """

    def __init__(self, buffer: ReplayBuffer, n: int, gamma: float) -> None:
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        self.buffer, self.n, self.gamma = buffer, n, gamma
        self.pending: deque[tuple[np.ndarray, Any, float]] = deque()

    def add(
        self,
        obs: np.ndarray,
        action: Any,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Add one environment step."""
        self.pending.append((np.array(obs, copy=True), np.array(action, copy=True), float(reward)))
        while len(self.pending) == self.n or (self.pending and (terminated or truncated)):
            ret = sum((self.gamma**k) * r for k, (_, _, r) in enumerate(self.pending))
            first, act, _ = self.pending.popleft()
            discount = self.gamma ** (len(self.pending) + 1)
            self.buffer.add(first, act, ret, next_obs, terminated, False, discount)

    def state_dict(self) -> dict[str, Any]:
        """The transitions still waiting for their return."""
        return {"pending": list(self.pending)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.pending = deque(state["pending"])


class FrameReplayBuffer(_ArrayStore):
    """Atari replay that stores each 84x84 uint8 frame once.

    A slot holds a transition's newest frame, action, reward, termination and the
    frame's position in its episode; a stack is rebuilt from the slot and the
    ``stack - 1`` before it, padded with the episode's first frame as Gymnasium's
    ``FrameStackObservation`` does, so it equals the observation exactly. The next
    observation of slot ``i`` is the stack at ``i + 1``; an episode's end stores its
    final frame in an extra slot, so truncations bootstrap. About 7.1 KB per transition.

    Example:
        >>> buf = FrameReplayBuffer(100, (), gamma=0.99, stack=4, frame_shape=(2, 2),
        ...                         action_dtype=np.int64, seed=0)
        >>> first = np.zeros((4, 2, 2), np.uint8)  # reset obs: 4 copies of frame 0
        >>> nxt = np.concatenate([first[1:], np.ones((1, 2, 2), np.uint8)])
        >>> buf.add(first, 1, 0.0, nxt, False, False)
        >>> buf.add(nxt, 0, 1.0, nxt, True, False)
        >>> b = sample(buf, 8)
        >>> bool((b.next_obs[:, -1] >= b.obs[:, -1]).all())
        True
    """

    ARRAYS = ("frames", "action", "reward", "terminated", "pos", "valid")

    def __init__(
        self,
        capacity: int,
        n_actions_shape: tuple[int, ...],
        gamma: float = 0.99,
        stack: int = 4,
        frame_shape: tuple[int, ...] = (84, 84),
        action_dtype: Any = np.int64,
        seed: int | None = None,
    ) -> None:
        if capacity < stack + 2:
            raise ValueError(f"capacity must be >= stack + 2 = {stack + 2}, got {capacity}")
        super().__init__(capacity, n_actions_shape, gamma, action_dtype, seed)
        self.stack = int(stack)
        self.frames = np.zeros((capacity, *frame_shape), dtype=np.uint8)
        self.pos = np.zeros(capacity, dtype=np.uint8)
        self.valid = np.zeros(capacity, dtype=bool)
        self._episode_pos = 0
        self._new_episode = True
        self._back = np.arange(self.stack - 1, -1, -1, dtype=np.int64)

    @property
    def bytes_per_transition(self) -> float:
        """Storage per slot, i.e. per transition when episodes are long."""
        return self.nbytes / self.capacity

    def _write(
        self, frame: np.ndarray, action: Any, reward: float, terminated: bool, valid: bool
    ) -> None:
        i = self.ptr
        self.frames[i], self.action[i], self.reward[i] = frame, action, reward
        self.terminated[i], self.valid[i] = terminated, valid
        self.pos[i] = min(self._episode_pos, self.stack - 1)
        self._advance()

    def add(
        self,
        obs: np.ndarray,
        action: Any,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Store one step; ``obs``/``next_obs`` are (stack, H, W) uint8 stacks."""
        if self._new_episode:
            self._episode_pos = 0
            self._new_episode = False
        self._write(obs[-1], action, reward, terminated, True)
        self._episode_pos += 1
        if terminated or truncated:
            self._write(next_obs[-1], 0, 0.0, False, False)
            self._new_episode = True

    def abandon_episode(self) -> None:
        """Drop the unfinished episode's last transition (resuming without the env's state)."""
        if not self._new_episode and self.size > 0:
            self.valid[(self.ptr - 1) % self.capacity] = False
        self._new_episode = True

    def field_specs(self) -> dict[str, tuple[tuple[int, ...], Any]]:
        """Shape (of one transition) and dtype of each :class:`Batch` field."""
        stack = ((self.stack, *self.frames.shape[1:]), np.dtype(np.uint8))
        scalar = ((), np.dtype(np.float32))
        action = (self.action.shape[1:], self.action.dtype)
        return dict(zip(Batch._fields, (stack, action, scalar, stack, scalar, scalar), strict=True))

    def sampleable(self, idx: np.ndarray) -> np.ndarray:
        """Which slots can be sampled: a transition whose stacks are all still stored."""
        age = (self.ptr - 1 - idx) % self.capacity
        lookback = np.minimum(self.pos[idx], self.stack - 1)
        ok: np.ndarray = self.valid[idx] & (age >= 1) & (age + lookback < self.size)
        return ok

    def sample_into(self, out: dict[str, np.ndarray]) -> None:
        """Fill ``out`` with a uniform sample of sampleable transitions (stacks rebuilt)."""
        if not self.valid[: self.size].any() or self.size < 2:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=len(out["reward"]))
        bad = ~self.sampleable(idx)
        for _ in range(1000):
            if not bad.any():
                break
            idx[bad] = self.rng.integers(0, self.size, size=int(bad.sum()))
            bad = ~self.sampleable(idx)
        else:
            raise ValueError("no sampleable transition in the replay buffer")
        flat = self.frames.shape[1:]
        for name, slots in (("obs", idx), ("next_obs", (idx + 1) % self.capacity)):
            back = np.minimum(self._back[None, :], self.pos[slots][:, None].astype(np.int64))
            frames = ((slots[:, None] - back) % self.capacity).ravel()
            np.take(self.frames, frames, axis=0, out=out[name].reshape(-1, *flat))
        for name in ("action", "reward", "terminated"):
            np.take(getattr(self, name), idx, axis=0, out=out[name])
        out["discount"].fill(self.gamma)

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to restore the buffer exactly (contents, episode position, RNG)."""
        return {
            "episode_pos": self._episode_pos,
            "new_episode": self._new_episode,
            **super().state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved."""
        super().load_state_dict(state)
        self._episode_pos = int(state["episode_pos"])
        self._new_episode = bool(state["new_episode"])


class SeedReplay:
    """One replay buffer (and n-step writer) per seed, sampled into ``(K, B, ...)`` tensors.

    ``writers``: what each seed's transitions are added through (its buffer, or an
    :class:`NStepWriter` in front of it); ``batch_size`` is per seed.

    Example:
        >>> bufs = [ReplayBuffer(8, (2,), (), action_dtype=np.int64, seed=s) for s in (0, 1)]
        >>> replay = SeedReplay(bufs, bufs, batch_size=4)
        >>> replay.add(np.zeros((2, 2)), np.array([0, 1]), np.ones(2), np.ones((2, 2)),
        ...            np.zeros(2, bool), np.zeros(2, bool))
        >>> replay.sample().action.tolist()
        [[0, 0, 0, 0], [1, 1, 1, 1]]
    """

    def __init__(
        self,
        buffers: Sequence[ReplayBuffer | FrameReplayBuffer],
        writers: Sequence[ReplayBuffer | FrameReplayBuffer | NStepWriter],
        batch_size: int,
        device: torch.device | str = "cpu",
    ) -> None:
        self.buffers, self.writers = list(buffers), list(writers)
        self.device = torch.device(device)
        specs = self.buffers[0].field_specs()
        self._host = {
            name: torch.from_numpy(np.zeros((len(self.buffers), batch_size, *shape), dtype))
            for name, (shape, dtype) in specs.items()
        }
        if self.device.type == "cuda":
            self._host = {name: t.pin_memory() for name, t in self._host.items()}
        self._numpy = {name: t.numpy() for name, t in self._host.items()}

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """Add one step of every seed (arrays with a leading seed axis)."""
        for k, writer in enumerate(self.writers):
            r, term, trunc = float(reward[k]), bool(terminated[k]), bool(truncated[k])
            writer.add(obs[k], action[k], r, next_obs[k], term, trunc)

    def sample(self) -> Batch:
        """One minibatch per seed: ``(K, B, ...)`` on the device (on CPU: overwritten next call)."""
        for k, buffer in enumerate(self.buffers):
            buffer.sample_into({name: array[k] for name, array in self._numpy.items()})
        if self.device.type == "cpu":
            return Batch(**self._host)
        return Batch(
            **{name: t.to(self.device, non_blocking=True) for name, t in self._host.items()}
        )


__all__ = ["Batch", "FrameReplayBuffer", "NStepWriter", "ReplayBuffer", "SeedReplay", "sample"]
