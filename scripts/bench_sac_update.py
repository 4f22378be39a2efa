"""PyTorch reference of `deer bench sac-update`: CleanRL's SAC update, timed.

The same networks, shapes and update as deer's `sac` agent (scripts/sac_reference.py checks
the numerics): each timed unit is two consecutive updates (one without and one with the
policy_frequency = 2 actor steps and alpha tuning), on minibatches drawn from a filled
replay buffer. As in deer, the actor step does not compute the critics' weight gradients
(their parameters stop requiring grad around it; CleanRL computes and drops them), so both
engines do the same arithmetic. Prints one JSON line with the per-update median in µs.
"""

import argparse
import json
import time

import torch

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class Actor(torch.nn.Module):
    def __init__(self, obs, act, hidden):
        super().__init__()
        self.fc1 = torch.nn.Linear(obs, hidden)
        self.fc2 = torch.nn.Linear(hidden, hidden)
        self.mean = torch.nn.Linear(hidden, act)
        self.log_std = torch.nn.Linear(hidden, act)

    def sample(self, x):
        h = torch.relu(self.fc2(torch.relu(self.fc1(x))))
        mean = self.mean(h)
        log_std = torch.tanh(self.log_std(h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        std = log_std.exp()
        normal = torch.distributions.Normal(mean, std)
        x_t = normal.rsample()
        y_t = torch.tanh(x_t)
        log_prob = normal.log_prob(x_t) - torch.log(1 - y_t.pow(2) + 1e-6)
        return y_t, log_prob.sum(1, keepdim=True)


class Q(torch.nn.Module):
    def __init__(self, obs, act, hidden):
        super().__init__()
        self.net = torch.nn.Sequential(
            torch.nn.Linear(obs + act, hidden), torch.nn.ReLU(),
            torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
            torch.nn.Linear(hidden, 1))

    def forward(self, x, a):
        return self.net(torch.cat([x, a], 1))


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
    obs, act, B = args.obs, args.act, args.batch
    actor = Actor(obs, act, args.hidden)
    qf1, qf2 = Q(obs, act, args.hidden), Q(obs, act, args.hidden)
    qf1_t, qf2_t = Q(obs, act, args.hidden), Q(obs, act, args.hidden)
    qf1_t.load_state_dict(qf1.state_dict())
    qf2_t.load_state_dict(qf2.state_dict())
    critic_params = list(qf1.parameters()) + list(qf2.parameters())
    q_opt = torch.optim.Adam(critic_params, lr=1e-3)
    a_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    log_alpha = torch.zeros(1, requires_grad=True)
    alpha_opt = torch.optim.Adam([log_alpha], lr=1e-3)
    alpha, target_entropy = 1.0, -float(act)
    n = 10_000
    buf = {
        "obs": torch.randn(n, obs), "act": torch.rand(n, act) * 2 - 1,
        "rew": torch.randn(n, 1), "next": torch.randn(n, obs),
        "done": (torch.rand(n, 1) < 0.01).float(),
    }

    def update(step):
        nonlocal alpha
        idx = torch.randint(0, n, (B,))
        o, a, r, o2, d = (buf[k][idx] for k in ("obs", "act", "rew", "next", "done"))
        with torch.no_grad():
            a2, lp2 = actor.sample(o2)
            min_q = torch.min(qf1_t(o2, a2), qf2_t(o2, a2)) - alpha * lp2
            y = r + (1 - d) * 0.99 * min_q
        loss = torch.nn.functional.mse_loss(qf1(o, a), y) + torch.nn.functional.mse_loss(qf2(o, a), y)
        q_opt.zero_grad()
        loss.backward()
        q_opt.step()
        if step % 2 == 0:
            for p_ in critic_params:
                p_.requires_grad_(False)
            for _ in range(2):
                pi, lp = actor.sample(o)
                actor_loss = (alpha * lp - torch.min(qf1(o, pi), qf2(o, pi))).mean()
                a_opt.zero_grad()
                actor_loss.backward()
                a_opt.step()
                with torch.no_grad():
                    _, lp = actor.sample(o)
                alpha_loss = (-log_alpha.exp() * (lp + target_entropy)).mean()
                alpha_opt.zero_grad()
                alpha_loss.backward()
                alpha_opt.step()
                alpha = log_alpha.exp().item()
            for p_ in critic_params:
                p_.requires_grad_(True)
        with torch.no_grad():
            for net, tgt in ((qf1, qf1_t), (qf2, qf2_t)):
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
