"""Writes deer-envs/tests/fixtures/pendulum_gymnasium.txt: gymnasium Pendulum-v1 steps
from set states under random actions, as IEEE-754 bit patterns, for a bit-for-bit test of
deer's native port that needs no Python in CI.

    python -m venv .venv && .venv/bin/pip install gymnasium==1.4.0
    .venv/bin/python scripts/pendulum_fixture.py

Lines: `S <theta bits> <theta_dot bits>` sets the state; `A <action f32 bits> <obs0> <obs1>
<obs2> <reward bits>` is one step (obs as float32 bits, reward as float64 bits).
"""

import pathlib

import gymnasium as gym
import numpy as np

OUT = pathlib.Path(__file__).resolve().parent.parent / "deer-envs/tests/fixtures/pendulum_gymnasium.txt"


def bits64(x):
    return str(int(np.float64(x).view(np.uint64)))


def bits32(x):
    return str(int(np.float32(x).view(np.uint32)))


def main():
    env = gym.make("Pendulum-v1").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    lines = [f"# gymnasium {gym.__version__}, numpy {np.__version__}"]
    for _ in range(8):
        th, thdot = rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1)
        env.state = np.array([th, thdot])
        lines.append(f"S {bits64(th)} {bits64(thdot)}")
        for _ in range(250):
            # Beyond the torque bounds too, to exercise the clipping.
            a = rng.uniform(-2.5, 2.5, size=(1,)).astype(np.float32)
            obs, r, terminated, truncated, _ = env.step(a)
            assert not terminated and not truncated
            lines.append("A " + " ".join([bits32(a[0]), *map(bits32, obs), bits64(r)]))
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT} ({len(lines)} lines)")


if __name__ == "__main__":
    main()
