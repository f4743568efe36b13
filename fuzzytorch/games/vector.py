"""Any Gymnasium env as a game of the protocol, through ``gymnasium.vector`` (one env per learner).

Not a torch function: :meth:`GymnasiumVectorGame.step` steps the envs (a side effect), so the engine runs it
eagerly, one tick per call (:attr:`GymnasiumVectorGame.pure` is False).  The envs reset themselves when their
episode ends (``autoreset_mode=SAME_STEP``): :meth:`~GymnasiumVectorGame.step` returns the final observation of an
ended episode (what the learner learns from) and keeps the first of the next one, which :meth:`reset` hands out when
the trainer restarts that learner.  Learner ``k``'s env is seeded once with ``seed + k``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from fuzzytorch.games.protocol import Box, Discrete, StepResult

ROLE = "agent"


class VectorState(NamedTuple):
    """The observation ``(L, n_obs)`` each learner's env shows and the steps ``(L,)`` of its episode."""

    obs: Tensor
    steps: Tensor


def _space(space, kind: str) -> Box | Discrete:
    import gymnasium

    if isinstance(space, gymnasium.spaces.Discrete):
        return Discrete(int(space.n))
    if isinstance(space, gymnasium.spaces.Box) and len(space.shape) == 1:
        names = tuple(f"{kind}_{i}" for i in range(space.shape[0]))
        return Box(names, tuple(float(v) for v in space.low), tuple(float(v) for v in space.high))
    raise ValueError(f"game=gymnasium takes a one-dimensional Box or a Discrete {kind} space, got {space}")


class GymnasiumVectorGame:
    """``learners`` copies of the Gymnasium env ``env_id`` as one game of the protocol (role ``"agent"``).

    Args:
        env_id: a registered Gymnasium id.
        learners: ``L``, one env each.
        seed: learner ``k``'s env is reset first with seed ``seed + k``.
        dtype: of the observations and rewards handed to the agents.
        max_steps: a time limit in place of the env's own (None: the env's).

    The observations are named ``obs_0 … obs_{n-1}`` with the space's bounds (set ``method.ranges`` where they are
    infinite or far wider than what the env visits).
    """

    roles = (ROLE,)
    pure = False

    def __init__(self, env_id: str, learners: int, seed: int, dtype: torch.dtype = torch.float64,
                 max_steps: int | None = None) -> None:
        import gymnasium

        self.gymnasium_id, self.learners, self.seed, self.dtype = env_id, learners, seed, dtype
        limit = {} if max_steps is None else {"max_episode_steps": max_steps}
        self.env = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(env_id, **limit)] * learners,
                                                  autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
        single = self.env.single_observation_space
        self._observation = _space(single, "obs")
        self._action = _space(self.env.single_action_space, "action")
        spec = gymnasium.spec(env_id)
        self.max_steps = int(max_steps or spec.max_episode_steps or 1000)
        self._next: Tensor | None = None  # the first observation of each env's next episode

    def observation_space(self, role: str = ROLE) -> Box:
        return self._observation

    def action_space(self, role: str = ROLE) -> Box | Discrete:
        return self._action

    def _tensor(self, values: np.ndarray) -> Tensor:
        return torch.as_tensor(np.asarray(values), dtype=self.dtype)

    def reset(self, keys: Tensor, episode: Tensor) -> VectorState:
        """The first call resets every env (learner ``k`` with seed ``seed + k``); later calls give each env's first
        observation of its next episode (the env reset itself when its episode ended)."""
        if self._next is None:
            obs, _ = self.env.reset(seed=[self.seed + k for k in range(self.learners)])
            self._next = self._tensor(obs)
        return VectorState(self._next.clone(), torch.zeros(self.learners, dtype=torch.int64))

    def observe(self, state: VectorState) -> dict[str, Tensor]:
        return {ROLE: state.obs}

    def step(self, state: VectorState, actions: dict[str, Tensor]) -> StepResult:
        action = actions[ROLE].detach().cpu()
        if isinstance(self._action, Discrete):
            sent = action.to(torch.int64).numpy()
            applied = action
        else:
            low, high = self._action.low[0], self._action.high[0]
            applied = action.clamp(low, high)
            sent = applied.numpy().astype(self.env.single_action_space.dtype).reshape(self.learners, -1)
        obs, reward, terminated, truncated, info = self.env.step(sent)
        done = np.logical_or(terminated, truncated)
        shown = np.array(obs, copy=True)
        if done.any():  # SAME_STEP: obs is the next episode's first; the learner learns from the final one
            for k in np.flatnonzero(done):
                shown[k] = info["final_obs"][k]
        self._next = self._tensor(obs)
        terminated_t = torch.as_tensor(terminated)
        return StepResult(VectorState(self._tensor(shown), state.steps + 1), {ROLE: self._tensor(reward)},
                          terminated_t, torch.as_tensor(truncated) & ~terminated_t, {ROLE: applied})
