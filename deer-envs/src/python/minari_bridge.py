"""What deer's Minari import and export run inside the embedded interpreter.

Arrays cross to Rust flattened (float32, or bool for flags) with their sizes beside them.
"""

import numpy as np


def _flat(episodes, field, dtype):
    return np.concatenate([np.asarray(getattr(e, field), dtype=dtype).reshape(-1) for e in episodes]) if episodes else np.zeros(0, dtype)


def load(dataset_id):
    """Every episode of a local Minari dataset, concatenated, as a dict."""
    import minari

    dataset = minari.load_dataset(dataset_id)
    episodes = list(dataset.iterate_episodes())
    for e in episodes:
        for field in ("observations", "actions"):
            value = getattr(e, field)
            if not isinstance(value, np.ndarray) or value.dtype == object:
                raise TypeError(f"episode {e.id}: {field} are not a Box space's arrays (deer reads only Box observations and actions)")
    lengths = np.asarray([len(e.rewards) for e in episodes], dtype=np.int64)
    obs_dim = int(np.prod(episodes[0].observations.shape[1:])) if episodes else 0
    action_dim = int(np.prod(episodes[0].actions.shape[1:])) if episodes else 0
    env_spec = dataset.spec.env_spec
    return {
        "observations": _flat(episodes, "observations", np.float32),
        "actions": _flat(episodes, "actions", np.float32),
        "rewards": _flat(episodes, "rewards", np.float32),
        "terminations": _flat(episodes, "terminations", np.bool_),
        "truncations": _flat(episodes, "truncations", np.bool_),
        "lengths": lengths,
        "obs_dim": obs_dim,
        "action_dim": action_dim,
        "env_id": env_spec.id if env_spec is not None else None,
    }


def save(dataset_id, observations, actions, rewards, terminations, truncations, lengths,
         obs_dim, action_dim, env_id, env_kwargs, max_episode_steps, obs_bounds, act_bounds, description):
    """Writes deer's episodes as a new local Minari dataset; returns its folder."""
    import gymnasium
    import minari
    from gymnasium.spaces import Box
    from minari.data_collector import EpisodeBuffer

    observations = np.asarray(observations, dtype=np.float32).reshape(-1, obs_dim)
    actions = np.asarray(actions, dtype=np.float32).reshape(-1, action_dim)
    buffers, row, step = [], 0, 0
    for k, t in enumerate(lengths):
        buffers.append(EpisodeBuffer(
            id=k,
            observations=observations[row:row + t + 1],
            actions=actions[step:step + t],
            rewards=np.asarray(rewards[step:step + t], dtype=np.float64),
            terminations=np.asarray(terminations[step:step + t], dtype=np.bool_),
            truncations=np.asarray(truncations[step:step + t], dtype=np.bool_),
        ))
        row += t + 1
        step += t
    env = None
    if env_id is not None:
        env = gymnasium.spec(env_id)
        env = gymnasium.envs.registration.EnvSpec(
            id=env.id, entry_point=env.entry_point, max_episode_steps=max_episode_steps, kwargs={**env.kwargs, **env_kwargs})
    low, high = (np.asarray(b, dtype=np.float32) for b in obs_bounds)
    alow, ahigh = (np.asarray(b, dtype=np.float32) for b in act_bounds)
    dataset = minari.create_dataset_from_buffers(
        dataset_id,
        buffers,
        env=env,
        observation_space=Box(low, high, dtype=np.float32),
        action_space=Box(alow, ahigh, dtype=np.float32),
        algorithm_name="deer collect",
        description=description,
    )
    return str(dataset.storage.data_path)
