"""PyTorch reference for the td3 plugin's update (CleanRL's td3_continuous_action.py).

Builds CleanRL's actor and twin critics with small shapes, one minibatch and the noise
that one update consumes, runs one update with the policy step (critic step, actor step
on the stepped critic, Polyak averaging of all three targets) and writes safetensors
files that tests/td3_vs_pytorch.rs reads:

  actor.safetensors, critic.safetensors   the initial weights (the plugin's parameter
                                          names, PyTorch's [out, in] layout); the targets
                                          start as copies, as in CleanRL
  data.safetensors                        the batch, the noise, and the expected results:
                                          losses, gradients (before any step), the weights
                                          after the update, the targets after Polyak

Usage: python scripts/td3_reference.py [out_dir]   (default tests/fixtures)
Needs torch and safetensors (CI reads the committed files).
"""

import copy
import os
import sys

import torch
from safetensors.torch import save_file

OBS, ACT, HIDDEN, BATCH = 5, 2, 32, 16
LOW, HIGH = -2.0, 2.0
GAMMA, TAU, LR = 0.99, 0.005, 3e-4
POLICY_NOISE, NOISE_CLIP = 0.2, 0.5


def mlp(sizes):
    return torch.nn.ModuleList(torch.nn.Linear(a, b) for a, b in zip(sizes, sizes[1:]))


def run(layers, x):
    for i, layer in enumerate(layers):
        x = layer(x)
        if i < len(layers) - 1:
            x = torch.relu(x)
    return x


class Actor(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.layers = mlp([OBS, HIDDEN, HIDDEN, ACT])
        self.register_buffer("scale", torch.full((ACT,), (HIGH - LOW) / 2))
        self.register_buffer("bias", torch.full((ACT,), (HIGH + LOW) / 2))

    def forward(self, obs):
        return torch.tanh(run(self.layers, obs)) * self.scale + self.bias


class Critic(torch.nn.Module):
    """CleanRL's qf1 and qf2, as the plugin's one module `q1`, `q2`."""

    def __init__(self):
        super().__init__()
        self.q1 = torch.nn.Module()
        self.q1.layers = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])
        self.q2 = torch.nn.Module()
        self.q2.layers = mlp([OBS + ACT, HIDDEN, HIDDEN, 1])

    def forward(self, obs, act):
        x = torch.cat([obs, act], 1)
        return run(self.q1.layers, x), run(self.q2.layers, x)


def weights(module):
    return {k: v.detach().clone().contiguous() for k, v in module.state_dict().items()
            if k not in ("scale", "bias")}


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(__file__), "..", "tests", "fixtures")
    os.makedirs(out, exist_ok=True)
    torch.manual_seed(7)
    actor, critic = Actor(), Critic()
    actor_target, critic_target = copy.deepcopy(actor), copy.deepcopy(critic)
    save_file(weights(actor), os.path.join(out, "actor.safetensors"))
    save_file(weights(critic), os.path.join(out, "critic.safetensors"))

    obs = torch.randn(BATCH, OBS)
    actions = torch.rand(BATCH, ACT) * (HIGH - LOW) + LOW
    rewards = torch.randn(BATCH)
    next_obs = torch.randn(BATCH, OBS)
    dones = (torch.rand(BATCH) < 0.25).float()
    noise = torch.randn(BATCH, ACT)

    q_optimizer = torch.optim.Adam(critic.parameters(), lr=LR)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=LR)

    # CleanRL's critic step.
    with torch.no_grad():
        clipped = (noise * POLICY_NOISE).clamp(-NOISE_CLIP, NOISE_CLIP) * actor_target.scale
        next_actions = (actor_target(next_obs) + clipped).clamp(LOW, HIGH)
        t1, t2 = critic_target(next_obs, next_actions)
        next_q = rewards + (1 - dones) * GAMMA * torch.min(t1, t2).view(-1)
    q1, q2 = critic(obs, actions)
    qf1_loss = torch.nn.functional.mse_loss(q1.view(-1), next_q)
    qf2_loss = torch.nn.functional.mse_loss(q2.view(-1), next_q)
    qf_loss = qf1_loss + qf2_loss
    q_optimizer.zero_grad()
    qf_loss.backward()
    critic_grads = {f"grad.critic.{k}": v.grad.detach().clone() for k, v in critic.named_parameters()}
    q_optimizer.step()

    # The actor step, on the stepped critic (only q1).
    actor_loss = -critic(obs, actor(obs))[0].mean()
    actor_optimizer.zero_grad()
    actor_loss.backward()
    actor_grads = {f"grad.actor.{k}": v.grad.detach().clone() for k, v in actor.named_parameters()}
    actor_optimizer.step()

    # Polyak.
    with torch.no_grad():
        for net, target in ((actor, actor_target), (critic, critic_target)):
            for p, tp in zip(net.parameters(), target.parameters()):
                tp.copy_(TAU * p + (1 - TAU) * tp)

    data = {
        "obs": obs, "actions": actions, "rewards": rewards, "next_obs": next_obs,
        "dones": dones, "noise": noise,
        "next_q": next_q,
        "qf1_loss": qf1_loss.detach().reshape(1), "qf2_loss": qf2_loss.detach().reshape(1),
        "actor_loss": actor_loss.detach().reshape(1),
        **critic_grads, **actor_grads,
        **{f"after.actor.{k}": v for k, v in weights(actor).items()},
        **{f"after.critic.{k}": v for k, v in weights(critic).items()},
        **{f"after.actor_target.{k}": v for k, v in weights(actor_target).items()},
        **{f"after.critic_target.{k}": v for k, v in weights(critic_target).items()},
    }
    save_file({k: v.contiguous() for k, v in data.items()}, os.path.join(out, "data.safetensors"))
    print(f"wrote {out}: qf1 {qf1_loss.item():.6f} qf2 {qf2_loss.item():.6f} actor {actor_loss.item():.6f}")


if __name__ == "__main__":
    main()
