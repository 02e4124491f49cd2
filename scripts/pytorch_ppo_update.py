#!/usr/bin/env python3
"""The PyTorch peer of `patrol bench learn`: CleanRL's PPO update, run by hand.

The networks, data and loss are those of `patrol_learn::bench::bench_ppo_update`: a
380-64-64-17 tanh categorical actor and a 380-64-64-1 tanh critic (CleanRL's `layer_init`:
orthogonal weights, gain sqrt(2), 0.01 for the actor's output and 1 for the critic's, zero
biases), Adam with eps 1e-5 and lr 3e-4, a batch of 4 minibatches of standard-normal
observations, clipped surrogate (0.2), clipped value loss, vf_coef 0.5, ent_coef 0,
per-minibatch advantage normalisation and global gradient-norm clipping at 0.5. The loop
body is CleanRL's `ppo.py` update, line for line (the approx-KL and clip-fraction
diagnostics included, as CleanRL computes them each minibatch).

It prints one JSON object per line: {"minibatch", "threads", "round", "per_sec"}, samples per
second counting minibatch rows through one gradient step, like the Rust benchmark.
`patrol bench learn --pytorch PYTHON` runs this script between its own rounds and reports
the ratio per round; run it alone with:

    python3 scripts/pytorch_ppo_update.py --rounds 3
    python3 scripts/pytorch_ppo_update.py --lean   # PyTorch without CleanRL's extras

It needs `torch` (e.g. `pip install torch`); nothing in CI runs it.
"""

import argparse
import json
import sys
import time


def agent_class():
    """CleanRL's `Agent` (imports torch here, so that `--help` works without it)."""
    global np, torch, nn
    import numpy as np
    import torch
    from torch import nn
    from torch.distributions.categorical import Categorical

    def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
        torch.nn.init.orthogonal_(layer.weight, std)
        torch.nn.init.constant_(layer.bias, bias_const)
        return layer

    class Agent(nn.Module):
        def __init__(self, obs_size, actions):
            super().__init__()
            self.critic = nn.Sequential(
                layer_init(nn.Linear(obs_size, 64)),
                nn.Tanh(),
                layer_init(nn.Linear(64, 64)),
                nn.Tanh(),
                layer_init(nn.Linear(64, 1), std=1.0),
            )
            self.actor = nn.Sequential(
                layer_init(nn.Linear(obs_size, 64)),
                nn.Tanh(),
                layer_init(nn.Linear(64, 64)),
                nn.Tanh(),
                layer_init(nn.Linear(64, actions), std=0.01),
            )

        def get_action_and_value(self, x, action):
            logits = self.actor(x)
            probs = Categorical(logits=logits)
            return action, probs.log_prob(action), probs.entropy(), self.critic(x)

    return Agent


def bench(minibatch, threads, min_time, lean=False, seed=3):
    """Samples/s of CleanRL's update; `lean` leaves out what CleanRL's loop adds to the
    arithmetic (to see how far PyTorch itself goes): no shuffle, so each minibatch is a
    contiguous slice instead of a row gather, no diagnostics, and `Adam(fused=True)`."""
    Agent = agent_class()
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs_size, actions, num_minibatches = 380, 17, 4
    clip_coef, vf_coef, ent_coef, max_grad_norm = 0.2, 0.5, 0.0, 0.5
    batch_size = minibatch * num_minibatches
    agent = Agent(obs_size, actions)
    optimizer = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5, fused=lean)
    b_obs = torch.randn(batch_size, obs_size)
    b_actions = torch.randint(0, actions, (batch_size,)).float()
    b_logprobs = -np.log(actions) + (torch.rand(batch_size) - 0.5) * 0.2
    b_advantages = torch.randn(batch_size)
    b_returns = torch.randn(batch_size)
    b_values = torch.randn(batch_size)
    b_inds = np.arange(batch_size)

    def epoch():
        if not lean:
            rng.shuffle(b_inds)
        clipfracs = []
        old_approx_kl = approx_kl = torch.zeros(())
        for start in range(0, batch_size, minibatch):
            mb_inds = b_inds[start : start + minibatch]
            if lean:
                mb_inds = slice(start, start + minibatch)
            _, newlogprob, entropy, newvalue = agent.get_action_and_value(
                b_obs[mb_inds], b_actions.long()[mb_inds]
            )
            logratio = newlogprob - b_logprobs[mb_inds]
            ratio = logratio.exp()
            if not lean:
                with torch.no_grad():
                    old_approx_kl = (-logratio).mean()
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > clip_coef).float().mean().item()]
            mb_advantages = b_advantages[mb_inds]
            mb_advantages = (mb_advantages - mb_advantages.mean()) / (
                mb_advantages.std() + 1e-8
            )
            pg_loss1 = -mb_advantages * ratio
            pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - clip_coef, 1 + clip_coef)
            pg_loss = torch.max(pg_loss1, pg_loss2).mean()
            newvalue = newvalue.view(-1)
            v_loss_unclipped = (newvalue - b_returns[mb_inds]) ** 2
            v_clipped = b_values[mb_inds] + torch.clamp(
                newvalue - b_values[mb_inds], -clip_coef, clip_coef
            )
            v_loss_clipped = (v_clipped - b_returns[mb_inds]) ** 2
            v_loss = 0.5 * torch.max(v_loss_unclipped, v_loss_clipped).mean()
            entropy_loss = entropy.mean()
            loss = pg_loss - ent_coef * entropy_loss + v_loss * vf_coef
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), max_grad_norm)
            optimizer.step()
        # Keep the diagnostics alive, as CleanRL logs them.
        return float(old_approx_kl), float(approx_kl), float(np.mean(clipfracs or [0.0]))

    epoch()  # warm-up, untimed (like the Rust benchmark's)
    t = time.perf_counter()
    rows = 0
    while time.perf_counter() - t < min_time:
        epoch()
        rows += batch_size
    return rows / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--first-round", type=int, default=0, help="number of the first round")
    p.add_argument("--min-time", type=float, default=0.6, help="seconds per measurement")
    p.add_argument(
        "--lean",
        action="store_true",
        help="no shuffle (contiguous minibatches), no diagnostics, fused Adam",
    )
    p.add_argument(
        "--configs",
        default="512x1,2048x1,512x2,2048x2",
        help="comma-separated MINIBATCHxTHREADS",
    )
    a = p.parse_args()
    try:
        configs = [tuple(int(v) for v in c.split("x")) for c in a.configs.split(",")]
        assert all(len(c) == 2 and min(c) > 0 for c in configs)
    except (ValueError, AssertionError):
        p.error(f"--configs {a.configs!r}: give MINIBATCHxTHREADS,... such as 512x1,2048x2")
    for r in range(a.first_round, a.first_round + a.rounds):
        for mb, threads in configs:
            per_sec = bench(mb, threads, a.min_time, a.lean)
            print(
                json.dumps(
                    {"minibatch": mb, "threads": threads, "round": r, "per_sec": per_sec}
                ),
                flush=True,
            )
    print(
        json.dumps({"torch": torch.__version__, "config": torch.__config__.parallel_info()}),
        file=sys.stderr,
    )


if __name__ == "__main__":
    main()
