"""PyTorch reference of the td3 plugin's `td3-bench`: CleanRL's TD3 update, timed.

The same networks, shapes and update as the plugin (scripts/td3_reference.py checks the
numerics): each timed unit is two consecutive updates (the critic step in both, the actor
step and Polyak averaging in the second, policy_frequency = 2), on minibatches drawn from a
filled replay buffer. As in CleanRL, the actor's backward pass also computes the critic's
gradients (unused). Prints one JSON line with the per-update median in µs.
"""

import argparse
import json
import time

import torch


def mlp(sizes):
    layers = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--obs", type=int, default=17)
    p.add_argument("--act", type=int, default=6)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=30)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    obs, act, h, B = args.obs, args.act, args.hidden, args.batch
    actor, qf1, qf2 = mlp([obs, h, h, act]), mlp([obs + act, h, h, 1]), mlp([obs + act, h, h, 1])
    actor_t, qf1_t, qf2_t = mlp([obs, h, h, act]), mlp([obs + act, h, h, 1]), mlp([obs + act, h, h, 1])
    for net, tgt in ((actor, actor_t), (qf1, qf1_t), (qf2, qf2_t)):
        tgt.load_state_dict(net.state_dict())
    q_opt = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=3e-4)
    a_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    scale = torch.ones(act)
    n = 10_000
    buf = {
        "obs": torch.randn(n, obs), "act": torch.rand(n, act) * 2 - 1,
        "rew": torch.randn(n), "next": torch.randn(n, obs),
        "done": (torch.rand(n) < 0.01).float(),
    }

    def policy(net, x):
        return torch.tanh(net(x)) * scale

    def update(step):
        idx = torch.randint(0, n, (B,))
        o, a, r, o2, d = (buf[k][idx] for k in ("obs", "act", "rew", "next", "done"))
        with torch.no_grad():
            noise = (torch.randn_like(a) * 0.2).clamp(-0.5, 0.5) * scale
            a2 = (policy(actor_t, o2) + noise).clamp(-1.0, 1.0)
            x2 = torch.cat([o2, a2], 1)
            y = r + (1 - d) * 0.99 * torch.min(qf1_t(x2), qf2_t(x2)).view(-1)
        x = torch.cat([o, a], 1)
        loss = (torch.nn.functional.mse_loss(qf1(x).view(-1), y)
                + torch.nn.functional.mse_loss(qf2(x).view(-1), y))
        q_opt.zero_grad()
        loss.backward()
        q_opt.step()
        if step % 2 == 0:
            actor_loss = -qf1(torch.cat([o, policy(actor, o)], 1)).mean()
            a_opt.zero_grad()
            actor_loss.backward()
            a_opt.step()
            with torch.no_grad():
                for net, tgt in ((actor, actor_t), (qf1, qf1_t), (qf2, qf2_t)):
                    for p_, tp in zip(net.parameters(), tgt.parameters()):
                        tp.data.copy_(0.005 * p_.data + 0.995 * tp.data)

    for s in range(10):
        update(s)
    times = []
    for s in range(args.repeats):
        t0 = time.perf_counter()
        update(2 * s + 1)
        update(2 * s + 2)
        times.append((time.perf_counter() - t0) / 2 * 1e6)
    times.sort()
    print(json.dumps({"threads": args.threads, "median_us": times[len(times) // 2],
                      "torch": torch.__version__}))


if __name__ == "__main__":
    main()
