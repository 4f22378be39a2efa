"""PyTorch reference for deer's SAC update (CleanRL's sac_continuous_action.py, v1.0).

Builds CleanRL's actor and twin critics with small shapes, one minibatch and the noise that
one update consumes, runs that update in PyTorch and writes everything to safetensors files
that deer-algos/tests/sac_vs_pytorch.rs reads:

  actor.safetensors, critic.safetensors   the initial weights (deer's parameter names,
                                          PyTorch's [out, in] layout)
  data.safetensors                        the batch, the noise, and the expected results:
                                          losses, gradients (before any step), the weights
                                          after the update, log alpha after it

Usage: python scripts/sac_reference.py [out_dir]   (default deer-algos/tests/fixtures)
Needs torch, numpy and safetensors (not part of deer's venv; CI reads the committed files).
"""

import math
import os
import sys

import torch
from safetensors.torch import save_file

OBS, ACT, HIDDEN, BATCH = 5, 2, 32, 16
LOW, HIGH = -2.0, 2.0
GAMMA, TAU, POLICY_LR, Q_LR = 0.99, 0.005, 3e-4, 1e-3
POLICY_FREQUENCY = 2
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def mlp(sizes):
    return torch.nn.ModuleList(torch.nn.Linear(a, b) for a, b in zip(sizes, sizes[1:]))


class Actor(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.trunk = mlp([OBS, HIDDEN, HIDDEN])
        self.mean = mlp([HIDDEN, ACT])
        self.log_std = mlp([HIDDEN, ACT])
        self.register_buffer("scale", torch.full((1, ACT), (HIGH - LOW) / 2))
        self.register_buffer("bias", torch.full((1, ACT), (HIGH + LOW) / 2))

    def sample(self, obs, eps):
        h = obs
        for layer in self.trunk:
            h = torch.relu(layer(h))
        mean = self.mean[0](h)
        log_std = torch.tanh(self.log_std[0](h))
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1)
        std = log_std.exp()
        normal = torch.distributions.Normal(mean, std)
        x_t = mean + std * eps  # normal.rsample() with this eps
        y_t = torch.tanh(x_t)
        action = y_t * self.scale + self.bias
        log_prob = normal.log_prob(x_t)
        log_prob -= torch.log(self.scale * (1 - y_t.pow(2)) + 1e-6)
        return action, log_prob.sum(1, keepdim=True)


class Critic(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.q1 = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])
        self.q2 = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])

    @staticmethod
    def run(layers, x):
        for i, layer in enumerate(layers):
            x = layer(x)
            if i + 1 < len(layers):
                x = torch.relu(x)
        return x

    def forward(self, obs, act):
        x = torch.cat([obs, act], 1)
        return self.run(self.q1, x), self.run(self.q2, x)


def params(module):
    """deer's names: ModuleList entries are `layers.i`."""
    out = {}
    for name, p in module.named_parameters():
        parts = name.split(".")
        out[".".join([parts[0], "layers", *parts[1:]])] = p
    return out


def main():
    out_dir = sys.argv[1] if len(sys.argv) > 1 else "deer-algos/tests/fixtures"
    os.makedirs(out_dir, exist_ok=True)
    torch.manual_seed(0)
    actor, critic = Actor(), Critic()
    target = Critic()
    target.load_state_dict(critic.state_dict())
    save_file({k: v.detach().clone() for k, v in params(actor).items()},
              os.path.join(out_dir, "actor.safetensors"))
    save_file({k: v.detach().clone() for k, v in params(critic).items()},
              os.path.join(out_dir, "critic.safetensors"))

    g = torch.Generator().manual_seed(1)
    data = {
        "obs": torch.randn(BATCH, OBS, generator=g),
        "actions": torch.rand(BATCH, ACT, generator=g) * (HIGH - LOW) + LOW,
        "rewards": torch.randn(BATCH, 1, generator=g),
        "next_obs": torch.randn(BATCH, OBS, generator=g),
        "terminated": (torch.rand(BATCH, 1, generator=g) < 0.25).float(),
        "noise_next": torch.randn(BATCH, ACT, generator=g),
    }
    for i in range(POLICY_FREQUENCY):
        data[f"noise_actor_{i}"] = torch.randn(BATCH, ACT, generator=g)
        data[f"noise_alpha_{i}"] = torch.randn(BATCH, ACT, generator=g)

    log_alpha = torch.zeros(1, requires_grad=True)
    target_entropy = -float(ACT)
    q_opt = torch.optim.Adam(critic.parameters(), lr=Q_LR)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=POLICY_LR)
    a_opt = torch.optim.Adam([log_alpha], lr=Q_LR)
    alpha = log_alpha.exp().item()

    # The actor's loss and gradients on the initial weights (a gradient check on its own).
    action, log_pi = actor.sample(data["obs"], data["noise_actor_0"])
    q1_pi, q2_pi = critic(data["obs"], action)
    loss = ((alpha * log_pi) - torch.min(q1_pi, q2_pi)).mean()
    actor.zero_grad()
    critic.zero_grad()
    loss.backward()
    data["expected.initial_actor_loss"] = loss.detach().reshape(1)
    for k, p in params(actor).items():
        data[f"expected.initial_actor_grad.{k}"] = p.grad.detach().clone()
    actor.zero_grad()
    critic.zero_grad()

    # One CleanRL update at a step where the policy is updated (policy_frequency times).
    with torch.no_grad():
        next_a, next_logp = actor.sample(data["next_obs"], data["noise_next"])
        q1_t, q2_t = target(data["next_obs"], next_a)
        min_q = torch.min(q1_t, q2_t) - alpha * next_logp
        next_q = data["rewards"] + (1 - data["terminated"]) * GAMMA * min_q
    q1, q2 = critic(data["obs"], data["actions"])
    qf1_loss = torch.nn.functional.mse_loss(q1, next_q)
    qf2_loss = torch.nn.functional.mse_loss(q2, next_q)
    q_opt.zero_grad()
    (qf1_loss + qf2_loss).backward()
    data["expected.qf1_loss"] = qf1_loss.detach().reshape(1)
    data["expected.qf2_loss"] = qf2_loss.detach().reshape(1)
    for k, p in params(critic).items():
        data[f"expected.critic_grad.{k}"] = p.grad.detach().clone()
    q_opt.step()

    for i in range(POLICY_FREQUENCY):
        action, log_pi = actor.sample(data["obs"], data[f"noise_actor_{i}"])
        q1_pi, q2_pi = critic(data["obs"], action)
        actor_loss = ((alpha * log_pi) - torch.min(q1_pi, q2_pi)).mean()
        actor_opt.zero_grad()
        actor_loss.backward()
        actor_opt.step()
        with torch.no_grad():
            _, log_pi = actor.sample(data["obs"], data[f"noise_alpha_{i}"])
        alpha_loss = (-log_alpha.exp() * (log_pi + target_entropy)).mean()
        a_opt.zero_grad()
        alpha_loss.backward()
        a_opt.step()
        alpha = log_alpha.exp().item()
    data["expected.actor_loss"] = actor_loss.detach().reshape(1)
    data["expected.alpha_loss"] = alpha_loss.detach().reshape(1)
    data["expected.log_alpha"] = log_alpha.detach().clone()

    with torch.no_grad():
        for p, tp in zip(critic.parameters(), target.parameters()):
            tp.data.copy_(TAU * p.data + (1 - TAU) * tp.data)
    for k, p in params(critic).items():
        data[f"expected.critic_after.{k}"] = p.detach().clone()
    for k, p in params(target).items():
        data[f"expected.target_after.{k}"] = p.detach().clone()
    for k, p in params(actor).items():
        data[f"expected.actor_after.{k}"] = p.detach().clone()

    save_file({k: v.contiguous() for k, v in data.items()}, os.path.join(out_dir, "data.safetensors"))
    print(f"wrote {out_dir}: qf1 {qf1_loss.item():.6f} qf2 {qf2_loss.item():.6f} "
          f"actor {actor_loss.item():.6f} alpha {alpha_loss.item():.6f} "
          f"log_alpha {log_alpha.item():.6f}")


if __name__ == "__main__":
    main()
