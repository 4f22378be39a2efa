"""Test envs for deer's `gymnasium` env plugin (deer-envs/tests/gymnasium_plugin.rs).

Importing this module registers them with gymnasium under the `DeerTest` namespace:

* `DeerTest/PointMass-v0`: a 1-D point mass, exact in binary floating point.
* `DeerTest/StepRaises-v0`: the point mass, raising on its 3rd step.
* `DeerTest/ResetRaises-v0`: the point mass, raising in `reset`.
* `DeerTest/BadObs-v0`: the point mass, returning a 3-element observation on its 2nd step.
"""

import gymnasium
import numpy as np
from gymnasium import spaces


class PointMass(gymnasium.Env):
    """A point mass on a line: observation [x, v], action a force in [-1, 1].

    `reset(seed=s)` puts it at x = (s mod 8) / 8 - 0.5 at rest; each step, with the action
    clipped, v += force * a * dt, then x += v * dt. The reward is -|x|; the episode
    terminates once |x| >= 1. With dyadic dt and force every value is exact. An action that
    is not an array of the action space's dtype is a TypeError.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        dt=0.5,
        force=1.0,
        action_dtype="float32",
        raise_on_step=None,
        raise_on_reset=False,
        bad_obs_on_step=None,
    ):
        self.dt = float(dt)
        self.force = float(force)
        self.raise_on_step = raise_on_step
        self.raise_on_reset = raise_on_reset
        self.bad_obs_on_step = bad_obs_on_step
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.dtype(action_dtype))
        self.x = 0.0
        self.v = 0.0
        self.steps = 0

    def _obs(self):
        return np.array([self.x, self.v], dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.raise_on_reset:
            raise ValueError("deer-test: reset refused on purpose")
        self.x = (0 if seed is None else seed % 8) / 8 - 0.5
        self.v = 0.0
        self.steps = 0
        return self._obs(), {}

    def step(self, action):
        self.steps += 1
        if self.raise_on_step == self.steps:
            raise RuntimeError(f"deer-test: step {self.steps} exploded on purpose")
        if not isinstance(action, np.ndarray) or action.dtype != self.action_space.dtype:
            want = self.action_space.dtype
            raise TypeError(f"deer-test: expected a {want} array, got {action!r}")
        a = float(np.clip(action[0], -1.0, 1.0))
        self.v += self.force * a * self.dt
        self.x += self.v * self.dt
        obs = self._obs()
        if self.bad_obs_on_step == self.steps:
            obs = np.append(obs, 0.0)
        return obs, -abs(self.x), bool(abs(self.x) >= 1.0), False, {"steps": self.steps}


def _register(name, **kwargs):
    gymnasium.register(id=f"DeerTest/{name}-v0", entry_point=PointMass, **kwargs)


_register("PointMass", max_episode_steps=5)
_register("StepRaises", kwargs={"raise_on_step": 3})
_register("ResetRaises", kwargs={"raise_on_reset": True})
_register("BadObs", kwargs={"bad_obs_on_step": 2})
