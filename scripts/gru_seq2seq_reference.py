"""PyTorch reference for deer's GRU seq2seq (the DEER paper's appendix, "Details of the
pretrained model"), written from the paper's equations with torch.nn.GRUCell and nn.Linear.

For two configurations (dot attention with ReLU embeddings and a mixed teacher-forcing
pattern; scaled-dot attention with plain embeddings, always fed its own predictions) it
draws PyTorch-initialised weights and a padded batch of information states with delays
0..D, runs the network, and writes what deer-encoders/tests/gru_seq2seq_vs_pytorch.rs
compares against:

  gru_seq2seq_<case>_weights.safetensors   the weights, under deer's parameter names
                                           (PyTorch's [out, in] layout)
  gru_seq2seq_<case>_data.safetensors      the batch, the teacher-forcing pattern, and the
                                           expected representation, predictions, per-row
                                           errors, loss and every parameter's gradient

Usage: python scripts/gru_seq2seq_reference.py [out_dir]   (default
deer-encoders/tests/fixtures). Needs torch and safetensors (not in deer's venv; CI reads the
committed files).

With --bench it is instead the PyTorch side of `deer bench pretrain`: it times training
steps (forward, backward, Adam) of the same network on random batches of the given shapes,
delays uniform in 1..D and teacher forcing with probability 0.5, and prints one JSON line
with the median µs per step.
"""

import argparse
import json
import os
import sys
import time

import torch
from safetensors.torch import save_file

STATE, ACTION, K1, K2, D = 3, 2, 8, 5, 4  # the fixtures' shapes
DELAYS = [4, 1, 0, 3, 2, 4]
MASKED_SCORE = -1e30


class Seq2Seq(torch.nn.Module):
    def __init__(self, attention, activation, state=STATE, action=ACTION, k1=K1, k2=K2):
        super().__init__()
        self.state_embedding = torch.nn.Linear(state, k2)
        self.action_embedding = torch.nn.Linear(action, k2)
        self.encoder_gru = torch.nn.GRUCell(k2, k1)
        self.decoder_state_embedding = torch.nn.Linear(state, k2)
        self.decoder_gru = torch.nn.GRUCell(k1 + k2, k1)
        self.output = torch.nn.Linear(2 * k1, state)
        self.attention = attention
        self.activation = activation
        self.k1 = k1

    def embed(self, layer, x):
        y = layer(x)
        return torch.relu(y) if self.activation == "relu" else y

    def forward(self, states, actions, delays, targets, true_state):
        n, steps, k1 = actions.shape[0], actions.shape[1], self.k1
        state = states.shape[1]
        h = self.encoder_gru(self.embed(self.state_embedding, states), torch.zeros(n, k1))
        hs = [h]
        for i in range(steps):
            new = self.encoder_gru(self.embed(self.action_embedding, actions[:, i]), h)
            real = (delays > i).unsqueeze(1)
            h = torch.where(real, new, h)
            hs.append(h)
        enc = torch.stack(hs, 1)  # [n, steps + 1, K1]
        valid = torch.arange(steps + 1).unsqueeze(0) <= delays.unsqueeze(1)

        def attend(query):
            scores = torch.bmm(enc, query.unsqueeze(2)).squeeze(2)
            if self.attention == "scaled_dot":
                scores = scores / k1**0.5
            scores = scores.masked_fill(~valid, MASKED_SCORE)
            weights = torch.softmax(scores, 1)
            return torch.bmm(weights.unsqueeze(1), enc).squeeze(1)

        hidden, predictions = h, []
        for i in range(steps):
            context = attend(hidden)
            if i == 0:
                previous = torch.zeros(n, state)
            else:
                feed = true_state[:, i : i + 1]
                previous = feed * targets[:, i - 1] + (1 - feed) * predictions[-1]
            x = torch.cat([self.embed(self.decoder_state_embedding, previous), context], 1)
            hidden = self.decoder_gru(x, hidden)
            predictions.append(self.output(torch.cat([hidden, context], 1)))
        return h, torch.stack(predictions, 1)


def deer_names(model):
    """The weights under deer's names: nn.GRUCell's weight_ih/weight_hh/bias_ih/bias_hh
    become `input.weight`, `hidden.weight`, `input.bias`, `hidden.bias`."""
    rename = {"weight_ih": "input.weight", "weight_hh": "hidden.weight", "bias_ih": "input.bias", "bias_hh": "hidden.bias"}
    out = {}
    for name, p in model.named_parameters():
        prefix, _, leaf = name.rpartition(".")
        out[f"{prefix}.{rename.get(leaf, leaf)}"] = p
    return out


def case(out_dir, name, seed, attention, activation, pattern):
    torch.manual_seed(seed)
    model = Seq2Seq(attention, activation)
    n = len(DELAYS)
    delays = torch.tensor(DELAYS)
    states = torch.randn(n, STATE)
    actions = torch.randn(n, D, ACTION)
    targets = torch.randn(n, D, STATE)
    pad = (torch.arange(D).unsqueeze(0) >= delays.unsqueeze(1)).unsqueeze(2)
    actions = actions.masked_fill(pad, 0.0)
    targets = targets.masked_fill(pad, 0.0)
    if pattern == "mixed":
        true_state = (torch.rand(n, D) < 0.5).float()
    else:
        true_state = torch.zeros(n, D)
    representation, predictions = model(states, actions, delays, targets, true_state)
    mask = (~pad).float()
    squared = ((predictions - targets) ** 2 * mask).sum(2)
    loss = masked_loss(predictions, targets, delays)
    rows = squared.sum(1) / (delays.clamp(min=1) * STATE)
    rows = torch.where(delays > 0, rows, torch.zeros_like(rows))
    loss.backward()
    named = deer_names(model)
    save_file({k: v.detach().contiguous() for k, v in named.items()}, os.path.join(out_dir, f"gru_seq2seq_{name}_weights.safetensors"))
    data = {
        "states": states,
        "actions": actions,
        "targets": targets,
        "delays": delays.to(torch.int64),
        "true_state": true_state,
        "representation": representation.detach(),
        "predictions": predictions.detach(),
        "row_errors": rows.detach(),
        "loss": loss.detach().reshape(1),
    }
    for k, v in named.items():
        data[f"grad.{k}"] = v.grad.contiguous()
    save_file({k: v.contiguous() for k, v in data.items()}, os.path.join(out_dir, f"gru_seq2seq_{name}_data.safetensors"))
    print(f"{name}: loss {loss.item():.6f}")


def masked_loss(predictions, targets, delays):
    steps, state = targets.shape[1], targets.shape[2]
    mask = (torch.arange(steps).unsqueeze(0) < delays.unsqueeze(1)).float().unsqueeze(2)
    return ((predictions - targets) ** 2 * mask).sum() / (delays.sum() * state)


def bench(args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = Seq2Seq("dot", "relu", args.state, args.action, args.hidden, args.embedding)
    optim = torch.optim.Adam(model.parameters(), lr=1e-3)
    n, d = args.batch, args.max_delay
    delays = torch.randint(1, d + 1, (n,))
    # Batches are cut to their longest delay, as deer's are.
    steps = int(delays.max())
    pad = (torch.arange(steps).unsqueeze(0) >= delays.unsqueeze(1)).unsqueeze(2)
    states = torch.randn(n, args.state)
    actions = torch.randn(n, steps, args.action).masked_fill(pad, 0.0)
    targets = torch.randn(n, steps, args.state).masked_fill(pad, 0.0)

    def step():
        true_state = (torch.rand(n, steps) < 0.5).float()
        optim.zero_grad(set_to_none=True)
        _, predictions = model(states, actions, delays, targets, true_state)
        masked_loss(predictions, targets, delays).backward()
        optim.step()

    for _ in range(5):
        step()
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        step()
        times.append((time.perf_counter() - start) * 1e6)
    times.sort()
    print(json.dumps({"median_us": times[len(times) // 2]}))


def main():
    if "--bench" in sys.argv:
        parser = argparse.ArgumentParser()
        parser.add_argument("--bench", action="store_true")
        for name, default in [("threads", 1), ("repeats", 20), ("state", 17), ("action", 6), ("hidden", 256), ("embedding", 64), ("max_delay", 8), ("batch", 256)]:
            parser.add_argument(f"--{name.replace('_', '-')}", type=int, default=default)
        bench(parser.parse_args())
        return
    out_dir = sys.argv[1] if len(sys.argv) > 1 else "deer-encoders/tests/fixtures"
    os.makedirs(out_dir, exist_ok=True)
    torch.set_default_dtype(torch.float32)
    case(out_dir, "dot", 1, "dot", "relu", "mixed")
    case(out_dir, "scaled", 2, "scaled_dot", "none", "predicted")


if __name__ == "__main__":
    main()
