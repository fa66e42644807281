"""The policy network (actor and critics share a body, or each has its own) and the GAIL discriminator.

Shapes: observations (B, T, D) go through `num_layers` x `hidden_units` SiLU
layers (ML-Agents' Swish), then optionally an LSTM of hidden size
memory_size / 2, then one categorical head per action branch (logits
concatenated, (B, T, sum(branches))) and one value head per reward signal
((B, T, S)). The LSTM state is (h, c), each (1, B, memory_size / 2).

With `network.critic: separate` (ML-Agents' default) the value heads sit on a
second body and LSTM of the same shape; the state is then the actor's and the
critic's memories side by side, (1, B, memory_size), so rollouts, sequences
and checkpoints carry both without knowing.
"""

from __future__ import annotations

import torch
from torch import nn

from vrdemo.policies.config import NetworkConfig


class RunningNorm(nn.Module):
    """Running mean/std of the observation (ML-Agents normalize); identity when off."""

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, dim: int, enabled: bool):
        super().__init__()
        self.enabled = enabled
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros(()))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        if not self.enabled:
            return
        x = x.reshape(-1, x.shape[-1])
        n = x.shape[0]
        total = self.count + n
        delta = x.mean(0) - self.mean
        new_mean = self.mean + delta * n / total
        m2 = self.var * self.count + x.var(0, unbiased=False) * n + delta**2 * self.count * n / total
        self.mean.copy_(new_mean)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + 1e-8), -5, 5)


class PolicyNet(nn.Module):
    def __init__(self, obs_dim: int, branches: tuple[int, ...], config: NetworkConfig, signals: int):
        super().__init__()
        self.branches = tuple(branches)
        self.config = config
        self.norm = RunningNorm(obs_dim, config.normalize)
        self.body = _body(obs_dim, config)
        width = config.hidden_units
        self.lstm = nn.LSTM(width, config.memory_size // 2, batch_first=True) if config.lstm else None
        out = config.memory_size // 2 if config.lstm else width
        self.policy_head = nn.Linear(out, sum(self.branches))
        self.value_head = nn.Linear(out, signals)
        self.critic_body: nn.Sequential | None = None
        self.critic_lstm: nn.LSTM | None = None
        if config.critic == "separate":
            self.critic_body = _body(obs_dim, config)
            self.critic_lstm = (
                nn.LSTM(width, config.memory_size // 2, batch_first=True) if config.lstm else None
            )
        if config.init == "mlagents":
            self._init_like_mlagents()
        else:
            nn.init.orthogonal_(self.policy_head.weight, 0.01)
            nn.init.zeros_(self.policy_head.bias)

    @torch.no_grad()
    def _init_like_mlagents(self) -> None:
        """ML-Agents' layers.py: body Kaiming-normal (linear gain), LSTM Xavier per gate with forget bias +1
        in both bias vectors, each branch's logits Kaiming-normal x 0.1, each value head Xavier; biases 0."""
        for body in (self.body, self.critic_body):
            for layer in body or ():
                if isinstance(layer, nn.Linear):
                    _kaiming_linear(layer.weight, 1.0)
                    nn.init.zeros_(layer.bias)
        for lstm in (self.lstm, self.critic_lstm):
            if lstm is None:
                continue
            H = lstm.hidden_size
            for name, param in lstm.named_parameters():
                for gate in range(4):
                    block = param[gate * H : (gate + 1) * H]
                    if "weight" in name:
                        nn.init.xavier_uniform_(block)
                    else:
                        block.fill_(1.0 if gate == 1 else 0.0)  # PyTorch's gate order i, f, g, o
        start = 0
        for size in self.branches:
            _kaiming_linear(self.policy_head.weight[start : start + size], 0.1)
            start += size
        for s in range(self.value_head.out_features):
            nn.init.xavier_uniform_(self.value_head.weight[s : s + 1])
        nn.init.zeros_(self.policy_head.bias)
        nn.init.zeros_(self.value_head.bias)

    @property
    def recurrent(self) -> bool:
        return self.lstm is not None

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor] | None:
        if self.lstm is None:
            return None
        h = torch.zeros(1, batch, self.lstm.hidden_size * (2 if self.critic_lstm is not None else 1))
        return h, h.clone()

    def forward(self, obs: torch.Tensor, state=None):
        """obs (B, T, D) -> logits (B, T, A), values (B, T, S), next state."""
        if self.critic_body is not None:
            return self._forward_separate(obs, state)
        x = self.body(self.norm(obs))
        if self.lstm is not None:
            if state is None:
                state = self.initial_state(obs.shape[0])
            x, state = self.lstm(x, state)
        return self.policy_head(x), self.value_head(x), state

    def _forward_separate(self, obs: torch.Tensor, state):
        if state is None and self.lstm is not None:
            state = self.initial_state(obs.shape[0])
        actor_state, critic_state = self.halves(state)
        logits, actor_state = self.actor(obs, actor_state)
        values, critic_state = self.critic(obs, critic_state)
        if actor_state is None or critic_state is None:
            return logits, values, None
        joined = tuple(torch.cat([a, c], -1) for a, c in zip(actor_state, critic_state))
        return logits, values, joined

    def halves(self, state):
        """A separate critic's state (h, c), each (1, B, memory_size), as the actor's and the critic's (h, c)."""
        if state is None:
            return None, None
        H = self.config.memory_size // 2
        h, c = state
        return (h[..., :H].contiguous(), c[..., :H].contiguous()), (
            h[..., H:].contiguous(),
            c[..., H:].contiguous(),
        )

    def halves_parameters(self) -> tuple[list[nn.Parameter], list[nn.Parameter]]:
        """A separate critic's net as the actor's parameters and the critic's (together: all of them)."""
        actor = [
            *self.body.parameters(),
            *(self.lstm.parameters() if self.lstm else ()),
            *self.policy_head.parameters(),
        ]
        critic = [p for p in self.parameters() if all(p is not q for q in actor)]
        return actor, critic

    def actor(self, obs: torch.Tensor, state=None):
        """A separate critic's actor alone: obs (B, T, D), its (h, c) -> logits (B, T, A), next (h, c)."""
        x = self.body(self.norm(obs))
        if self.lstm is not None:
            x, state = self.lstm(x, state)
        return self.policy_head(x), state

    def critic(self, obs: torch.Tensor, state=None):
        """A separate critic alone: obs (B, T, D), its (h, c) -> values (B, T, S), next (h, c)."""
        assert self.critic_body is not None, "the critic shares the actor's body (network.critic: shared)"
        x = self.critic_body(self.norm(obs))
        if self.critic_lstm is not None:
            x, state = self.critic_lstm(x, state)
        return self.value_head(x), state

    def split(self, logits: torch.Tensor) -> list[torch.Tensor]:
        return list(torch.split(logits, list(self.branches), dim=-1))


def _uniform_branches(net: PolicyNet) -> int | None:
    sizes = set(net.branches)
    return sizes.pop() if len(sizes) == 1 else None


def sample_actions(
    net: PolicyNet, logits: torch.Tensor, generator: torch.Generator | None, greedy: bool = False
) -> torch.Tensor:
    """(..., branches) int64 actions, one categorical draw per branch (Gumbel-max: one draw for all branches)."""
    size = _uniform_branches(net)
    if size is not None:
        grouped = logits.reshape(*logits.shape[:-1], len(net.branches), size)
        if greedy:
            return grouped.argmax(-1)
        u = torch.rand(grouped.shape, generator=generator).clamp_(1e-12, 1.0)
        return (grouped - torch.log(-torch.log(u))).argmax(-1)
    parts = net.split(logits)
    if greedy:
        return torch.stack([p.argmax(-1) for p in parts], -1)
    flat = [
        torch.multinomial(torch.softmax(p.reshape(-1, p.shape[-1]), -1), 1, generator=generator).reshape(
            p.shape[:-1]
        )
        for p in parts
    ]
    return torch.stack(flat, -1)


def branch_log_probs_entropy(
    net: PolicyNet, logits: torch.Tensor, actions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """log pi_j(a_j|s) and the entropy of each branch, both (..., branches), from one log-softmax."""
    size = _uniform_branches(net)
    if size is not None:  # one log-softmax for all branches
        log_soft = torch.log_softmax(logits.reshape(*logits.shape[:-1], len(net.branches), size), -1)
        entropy = -(log_soft.exp() * log_soft).sum(-1)
        return log_soft.gather(-1, actions.unsqueeze(-1)).squeeze(-1), entropy
    per_branch, entropies = [], []
    for j, part in enumerate(net.split(logits)):
        log_soft = torch.log_softmax(part, -1)
        per_branch.append(log_soft.gather(-1, actions[..., j : j + 1]).squeeze(-1))
        entropies.append(-(log_soft.exp() * log_soft).sum(-1))
    return torch.stack(per_branch, -1), torch.stack(entropies, -1)


def _body(obs_dim: int, config: NetworkConfig) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = obs_dim
    for _ in range(config.num_layers):
        layers += [nn.Linear(width, config.hidden_units), nn.SiLU()]
        width = config.hidden_units
    return nn.Sequential(*layers)


def _kaiming_linear(weight: torch.Tensor, gain: float) -> None:
    nn.init.kaiming_normal_(weight, nonlinearity="linear")
    weight.mul_(gain)


VAIL_CODE = 128  # the size of VAIL's code z (ML-Agents' DiscriminatorNetwork.z_size)


class Discriminator(nn.Module):
    """GAIL's D(s[, a]): 2 x hidden SiLU layers, one logit (expert = 1).

    With `use_vail` (VAIL, Peng et al. 2018; ML-Agents' `use_vail`) the layers end in the mean of a code z of
    VAIL_CODE numbers, z = mean + sigma * noise while D trains (the mean alone for the reward), and the logit is
    read from z: a bottleneck whose information about the input a KL term holds near a target, so that D cannot
    win by details a policy cannot copy."""

    beta: torch.Tensor

    def __init__(
        self,
        obs_dim: int,
        branches: tuple[int, ...],
        hidden: int,
        use_actions: bool,
        init: str = "torch",
        use_vail: bool = False,
    ):
        super().__init__()
        self.branches = tuple(branches)
        self.use_actions = use_actions
        self.use_vail = use_vail
        width = obs_dim + (sum(branches) if use_actions else 0)
        self.net = nn.Sequential(
            nn.Linear(width, hidden),
            nn.SiLU(),
            nn.Linear(hidden, hidden),
            nn.SiLU(),
            nn.Linear(hidden, VAIL_CODE if use_vail else 1),
        )
        self.estimator: nn.Linear | None = None
        if use_vail:
            self.z_sigma = nn.Parameter(torch.ones(VAIL_CODE))
            self.estimator = nn.Linear(VAIL_CODE, 1)
            # the KL term's weight: a dual variable, stepped by gail_update, not by the optimizer
            self.register_buffer("beta", torch.zeros(()))
        if (
            init == "mlagents"
        ):  # gail_reward_provider.py: encoder Kaiming-normal, z's mean x 0.1, estimator Xavier x 0.2
            with torch.no_grad():
                layers = [m for m in self.net if isinstance(m, nn.Linear)]
                for layer in layers[:-1]:
                    _kaiming_linear(layer.weight, 1.0)
                if self.estimator is not None:
                    _kaiming_linear(layers[-1].weight, 0.1)
                    layers.append(self.estimator)
                nn.init.xavier_uniform_(layers[-1].weight)
                layers[-1].weight.mul_(0.2)
                for layer in layers:
                    nn.init.zeros_(layer.bias)

    def inputs(self, obs: torch.Tensor, actions: torch.Tensor | None) -> torch.Tensor:
        if not self.use_actions:
            return obs
        assert actions is not None, "this discriminator reads the actions too"
        onehots = [nn.functional.one_hot(actions[..., j], n).float() for j, n in enumerate(self.branches)]
        return torch.cat([obs, *onehots], -1)

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The logit; with VAIL read from z's mean, or from a sampled z when a generator is given."""
        return self.logit(self.net(x), generator)

    def logit(self, code: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The logit from the layers' output (`code`): that output itself, or with VAIL the estimator's reading
        of z, the code (z's mean) plus sigma * noise when a generator is given."""
        if self.estimator is None:
            return code.squeeze(-1)
        if generator is not None:
            code = code + torch.randn(code.shape, generator=generator) * self.z_sigma
        return self.estimator(code).squeeze(-1)
