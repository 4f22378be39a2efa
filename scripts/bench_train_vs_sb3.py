"""SAC training on HalfCheetah-v5, deer against Stable-Baselines3, side by side.

Both train with the same settings for the same number of env steps (one update per step
after `learning_starts` random steps, batch 256, [256, 256] networks, a 1e6 replay buffer,
SB3's learning rates and its every-step actor update), once per thread count, one run at a
time. The script reports each run's steps/s (total steps over the wall time of training,
as each engine counts it) and peak resident memory (the child's `ru_maxrss`).

    python scripts/bench_train_vs_sb3.py --deer target/release/deer --steps 5000

Run it with a Python that has `stable-baselines3==2.9.2`, `gymnasium[mujoco]==1.4.0` and
`mujoco==3.17.0` (deer's own venv has no torch): `pip install stable-baselines3==2.9.2
"gymnasium[mujoco]==1.4.0" mujoco==3.17.0` into a separate venv.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

LEARNING_STARTS = 1000
BATCH = 256
HIDDEN = [256, 256]
BUFFER = 1_000_000
LR = 3e-4  # SB3's one learning rate for the actor, the critics and alpha

DEER_SPEC = """\
# Written by scripts/bench_train_vs_sb3.py: SB3's SAC settings in deer's terms.
seed = {seed}
[env]
type = "half_cheetah"
[delay]
type = "constant"
delay = 0
[encoder]
type = "identity"
[agent]
type = "sac"
hidden = {hidden}
buffer_size = {buffer}
batch_size = {batch}
learning_starts = {learning_starts}
policy_lr = {lr}
q_lr = {lr}
policy_frequency = 1
target_network_frequency = 1
[train]
total_steps = {steps}
warmup_steps = {learning_starts}
updates_per_step = 1
log_every = 1000
[eval]
every = 0
episodes = 1
"""


def sb3_worker(steps: int, threads: int, seed: int) -> None:
    """Trains SB3's SAC in this process and prints one JSON line."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(threads)
    env = gym.make("HalfCheetah-v5")
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=LR,
        buffer_size=BUFFER,
        learning_starts=LEARNING_STARTS,
        batch_size=BATCH,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": HIDDEN},
        device="cpu",
        seed=seed,
        verbose=0,
    )
    from stable_baselines3.common.callbacks import BaseCallback

    class LearningStartsClock(BaseCallback):
        """Notes the time when the first update is due."""

        def __init__(self):
            super().__init__()
            self.at = None

        def _on_step(self) -> bool:
            if self.at is None and self.num_timesteps >= LEARNING_STARTS:
                self.at = time.perf_counter()
            return True

    clock = LearningStartsClock()
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=clock)
    end = time.perf_counter()
    print(json.dumps({"steps": steps, "seconds": end - start, "update_seconds": end - clock.at}))


def measured(cmd, env, cwd) -> tuple[str, float]:
    """Runs `cmd` and returns its stdout and peak RSS in MiB. A fresh wrapper process waits
    for it, so the wrapper's `RUSAGE_CHILDREN` maximum is this one command's alone."""
    wrapper = (
        "import json, resource, subprocess, sys;"
        "p = subprocess.run(sys.argv[1:], capture_output=True);"
        "sys.stderr.buffer.write(p.stderr);"
        "print(json.dumps({'rc': p.returncode, 'out': p.stdout.decode(),"
        " 'rss_kib': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", wrapper, *cmd], env=env, cwd=cwd, capture_output=True, check=False
    )
    if proc.returncode != 0:
        sys.exit(f"measuring {cmd[0]} failed:\n{proc.stderr.decode(errors='replace')}")
    result = json.loads(proc.stdout)
    if result["rc"] != 0:
        sys.exit(
            f"{cmd[0]} failed with exit code {result['rc']}:\n"
            + proc.stderr.decode(errors="replace")
        )
    return result["out"], result["rss_kib"] / 1024.0


def thread_env(threads: int) -> dict:
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "RAYON_NUM_THREADS"):
        env[var] = str(threads)
    return env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--deer", default="target/release/deer", help="the deer binary")
    parser.add_argument("--steps", type=int, default=5000, help="env steps per run")
    parser.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sb3-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.sb3_worker:
        sb3_worker(args.steps, int(args.threads), args.seed)
        return
    if args.steps <= LEARNING_STARTS:
        sys.exit(f"--steps must be above learning_starts ({LEARNING_STARTS})")
    deer = pathlib.Path(args.deer).resolve()
    if not deer.is_file():
        sys.exit(f"no deer binary at {deer} (build it: cargo build --release)")
    rows = []
    with tempfile.TemporaryDirectory(prefix="deer-vs-sb3-") as tmp:
        spec = pathlib.Path(tmp) / "half-cheetah-sb3-settings.toml"
        spec.write_text(
            DEER_SPEC.format(
                seed=args.seed,
                hidden=HIDDEN,
                buffer=BUFFER,
                batch=BATCH,
                learning_starts=LEARNING_STARTS,
                lr=LR,
                steps=args.steps,
            )
        )
        for threads in [int(t) for t in args.threads.split(",")]:
            env = thread_env(threads)
            out, sb3_rss = measured(
                [sys.executable, os.path.abspath(__file__), "--sb3-worker", "--steps",
                 str(args.steps), "--threads", str(threads), "--seed", str(args.seed)],
                env,
                tmp,  # MuJoCo's Python side writes MUJOCO_LOG.TXT into its working folder
            )
            sb3 = json.loads(out.strip().splitlines()[-1])
            sb3_sps = sb3["steps"] / sb3["seconds"]
            sb3_update_sps = (args.steps - LEARNING_STARTS) / sb3["update_seconds"]
            runs = pathlib.Path(tmp) / f"runs{threads}"
            _, deer_rss = measured(
                [str(deer), "run", str(spec), "--quiet", "--runs-dir", str(runs),
                 "--threads", str(threads)],
                env,
                tmp,
            )
            (summary_path,) = runs.glob("*/summary.json")
            summary = json.loads(summary_path.read_text())
            deer_sps = summary["steps_per_second"]
            # `time/sps` at step LEARNING_STARTS (log_every divides it) dates the first update.
            metrics = (summary_path.parent / "metrics.csv").read_text().splitlines()
            (sps_at_start,) = [
                float(line.split(",")[2])
                for line in metrics
                if line.startswith(f"{LEARNING_STARTS},time/sps,")
            ]
            deer_update_seconds = args.steps / deer_sps - LEARNING_STARTS / sps_at_start
            deer_update_sps = (args.steps - LEARNING_STARTS) / deer_update_seconds
            rows.append(
                (threads, deer_sps, sb3_sps, deer_update_sps, sb3_update_sps, deer_rss, sb3_rss)
            )
    print(
        f"SAC on HalfCheetah-v5, {args.steps} env steps per run ({LEARNING_STARTS} random, "
        "then 1 update each); steps/s over the whole run and over the update phase alone"
    )
    print(
        f"{'threads':<8}{'deer':>9}{'SB3':>9}{'ratio':>8}{'deer upd':>10}{'SB3 upd':>9}"
        f"{'ratio':>8}{'deer MiB':>10}{'SB3 MiB':>9}{'ratio':>8}"
    )
    for threads, deer_sps, sb3_sps, deer_upd, sb3_upd, deer_rss, sb3_rss in rows:
        print(
            f"{threads:<8}{deer_sps:>9.1f}{sb3_sps:>9.1f}{deer_sps / sb3_sps:>7.2f}x"
            f"{deer_upd:>10.1f}{sb3_upd:>9.1f}{deer_upd / sb3_upd:>7.2f}x"
            f"{deer_rss:>10.0f}{sb3_rss:>9.0f}{deer_rss / sb3_rss:>7.2f}x"
        )


if __name__ == "__main__":
    main()
