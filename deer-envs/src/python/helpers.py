"""Helpers that deer's `gymnasium` env plugin runs inside its embedded interpreter."""

import numpy as np


def get_state(env):
    """The simulator state: MuJoCo's qpos then qvel, or a classic env's `state`; else None."""
    u = env.unwrapped
    if hasattr(u, "data") and hasattr(u, "set_state"):
        return np.concatenate([u.data.qpos, u.data.qvel]).astype(np.float64)
    state = getattr(u, "state", None)
    if state is not None:
        return np.asarray(state, dtype=np.float64).ravel()
    return None


def set_state(env, state):
    """Sets the state in get_state's layout and returns the observation there."""
    u = env.unwrapped
    state = np.asarray(state, dtype=np.float64)
    if hasattr(u, "data") and hasattr(u, "set_state"):
        nq = u.model.nq
        u.set_state(state[:nq], state[nq:])
    elif hasattr(u, "state"):
        u.state = state.copy()
    else:
        raise TypeError(f"{type(u).__name__} has no settable state (no MuJoCo data, no `state`)")
    return u._get_obs()


def box_bounds(space, what):
    """(low, high, shape) of a Box space, bounds as flat float64; a TypeError otherwise."""
    from gymnasium.spaces import Box

    if not isinstance(space, Box):
        raise TypeError(f"the {what} space is {space!r}; deer supports only Box spaces")
    low = np.asarray(space.low, dtype=np.float64).ravel()
    high = np.asarray(space.high, dtype=np.float64).ravel()
    return low, high, tuple(int(n) for n in space.shape)
