"""Steps/s of a gymnasium env in a plain Python loop: the reference of `deer bench env`.

The loop is what a Python user would write, with the actions made beforehand (as deer's
loops do): `obs, r, term, trunc, _ = env.step(a)`, resetting when an episode ends.
Prints one JSON line: {"id": ..., "steps": ..., "seconds": ..., "steps_per_s": ...}.
"""

import argparse
import json
import time

import gymnasium as gym
import numpy as np


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--id", required=True)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make(args.id)
    space = env.action_space
    rng = np.random.default_rng(args.seed)
    actions = [
        rng.uniform(space.low, space.high).astype(space.dtype) for _ in range(args.steps)
    ]
    env.reset(seed=args.seed)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    seconds = time.perf_counter() - start
    print(json.dumps({
        "id": args.id,
        "steps": args.steps,
        "seconds": seconds,
        "steps_per_s": args.steps / seconds,
    }))


if __name__ == "__main__":
    main()
