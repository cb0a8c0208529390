"""PlaNet's recurrent state-space model (Hafner et al. 2019) with reward and cost heads, and the
one-step latent ensemble whose disagreement is visual CAP's penalty u (Sekar et al. 2020).

Letters: B sequences, T steps, N candidates, H planning horizon, A action dims, D belief size
(`belief`, 200), Z stochastic state size (`state`, 30), E ensemble members.

The latent state at step t is (h_t, s_t): h_t the deterministic belief, h_t = GRU(h_{t-1},
f(s_{t-1}, a_{t-1})); s_t Gaussian, from the prior p(s_t | h_t) in imagination or the posterior
q(s_t | h_t, e_t) when the image embedding e_t is seen. Heads on the feature [h_t, s_t] decode the
image (a Gaussian of unit variance on every pixel: summed squared error), the reward (a
unit-variance Gaussian: squared error) and the cost received on arriving at step t: by default
(`cost_head="logistic"`, the CAP authors' model for a binary cost) the logit of the probability
that the step costs, trained with binary cross-entropy; `"regression"`, a squared error.

The loss of a chunk is image + reward + cost error minus nothing else, plus `kl_scale` times the
KL of posterior to prior, each step's KL (summed over Z) clamped from below at `free_nats`, and
balanced as in DreamerV2: `kl_balance` * KL(sg(q) || p) + (1 - `kl_balance`) * KL(q || sg(p))
(0.5 is the plain KL; the value is the same, only the gradients differ).

Images are uint8 (.., 64, 64, 3) with 5-bit colour; `preprocess` maps them to [-0.5, 0.5) with
uniform dequantisation noise of one 5-bit level, as PlaNet.

`LatentEnsemble` holds E one-step models g_i(h_t, s_t, a_t) -> mean of the next posterior state,
trained on the posterior means of real sequences (features detached: it does not shape the
model); u(h, s, a) is the variance across members, averaged over Z (zero when the members agree).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 (the torch convention)

from prudent.config import param, validate
from prudent.models.ensemble import EnsembleMLP


@dataclass
class RSSMConfig:
    """Sizes and loss weights of the latent model (PlaNet's defaults)."""

    belief: int = param(200, "D, deterministic belief size", ge=1)
    state: int = param(30, "Z, stochastic state size", ge=1)
    hidden: int = param(200, "hidden width of the transition, posterior and head MLPs", ge=1)
    depth: int = param(32, "channels of the first convolution (doubled at each of the 4 layers)", ge=1)
    min_std: float = param(0.1, "floor of the prior's and posterior's std", gt=0)
    free_nats: float = param(3.0, "each step's KL (summed over Z) is clamped from below at this", ge=0)
    kl_balance: float = param(0.8, "weight of the prior's side of the KL (0.5: plain KL)", ge=0, le=1)
    kl_scale: float = param(1.0, "weight of the KL term", ge=0)
    cost_head: Literal["logistic", "regression"] = param(
        "logistic", "the cost head: the logit of a binary cost (CAP's authors), or a regression of the cost"
    )
    cost_scale: float = param(1.0, "weight of the cost head's loss", ge=0)
    ensemble: int = param(5, "E, members of the one-step latent ensemble (u)", ge=2)
    ensemble_hidden: int = param(200, "hidden width of each member (2 layers)", ge=1)

    def __post_init__(self) -> None:
        validate(self)


def preprocess(images: torch.Tensor, generator: torch.Generator | None = None, noise: bool = True) -> torch.Tensor:
    """uint8 (..., H, W, 3) -> float (..., 3, H, W) in [-0.5, 0.5), plus dequantisation noise of one
    5-bit level (1/32) when `noise`."""
    x = images.float().movedim(-1, -3) / 256.0 - 0.5
    if noise:
        x = x + torch.rand(x.shape, generator=generator, device=x.device) / 32.0
    return x


def gaussian_kl(mean_q, std_q, mean_p, std_p) -> torch.Tensor:
    """KL(N(mean_q, std_q^2) || N(mean_p, std_p^2)) summed over the last dim."""
    var_q, var_p = std_q.square(), std_p.square()
    return (torch.log(std_p / std_q) + (var_q + (mean_q - mean_p).square()) / (2 * var_p) - 0.5).sum(-1)


class Encoder(nn.Module):
    """(B, 3, 64, 64) -> (B, 32 * depth): four stride-2 4x4 convolutions with ReLU (PlaNet)."""

    def __init__(self, depth: int) -> None:
        super().__init__()
        channels = [3, depth, 2 * depth, 4 * depth, 8 * depth]
        self.convs = nn.ModuleList(nn.Conv2d(a, b, 4, stride=2) for a, b in itertools.pairwise(channels))
        self.out_features = 8 * depth * 2 * 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for conv in self.convs:
            x = F.relu(conv(x))
        return x.flatten(1)


class Decoder(nn.Module):
    """(B, D + Z) -> (B, 3, 64, 64): a linear layer, then four stride-2 transposed convolutions."""

    def __init__(self, features: int, depth: int) -> None:
        super().__init__()
        self.width = 32 * depth
        self.linear = nn.Linear(features, self.width)
        channels, kernels = [self.width, 4 * depth, 2 * depth, depth, 3], [5, 5, 6, 6]
        self.deconvs = nn.ModuleList(
            nn.ConvTranspose2d(a, b, k, stride=2) for a, b, k in zip(channels, channels[1:], kernels, strict=False)
        )

    def forward(self, feature: torch.Tensor) -> torch.Tensor:
        x = self.linear(feature).view(-1, self.width, 1, 1)
        for i, deconv in enumerate(self.deconvs):
            x = deconv(x)
            if i < len(self.deconvs) - 1:
                x = F.relu(x)
        return x


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


@dataclass
class LatentSequence:
    """Posterior and prior statistics along a chunk, each (B, T, .)."""

    beliefs: torch.Tensor
    states: torch.Tensor  # posterior samples
    post_mean: torch.Tensor
    post_std: torch.Tensor
    prior_mean: torch.Tensor
    prior_std: torch.Tensor

    @property
    def features(self) -> torch.Tensor:
        return torch.cat([self.beliefs, self.states], -1)


class RSSM(nn.Module):
    """PlaNet's model over 64 x 64 images and A-dimensional actions; see the module docstring."""

    def __init__(self, act_dim: int, cfg: RSSMConfig) -> None:
        super().__init__()
        self.cfg, self.act_dim = cfg, act_dim
        D, Z, hid = cfg.belief, cfg.state, cfg.hidden
        self.encoder = Encoder(cfg.depth)
        self.decoder = Decoder(D + Z, cfg.depth)
        self.embed_state_action = nn.Linear(Z + act_dim, D)
        self.cell = nn.GRUCell(D, D)
        self.prior_net = _mlp([D, hid, 2 * Z])
        self.posterior_net = _mlp([D + self.encoder.out_features, hid, 2 * Z])
        self.reward_head = _mlp([D + Z, hid, hid, 1])
        self.cost_head = _mlp([D + Z, hid, hid, 1])

    def initial(self, batch: int, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """Zero belief (batch, D) and state (batch, Z)."""
        return torch.zeros(batch, self.cfg.belief, device=device), torch.zeros(batch, self.cfg.state, device=device)

    def _gaussian(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw = out.chunk(2, -1)
        return mean, F.softplus(raw) + self.cfg.min_std

    def transition(self, belief: torch.Tensor, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """h_t = GRU(h_{t-1}, f(s_{t-1}, a_{t-1})): (N, D), (N, Z), (N, A) -> (N, D)."""
        return self.cell(F.elu(self.embed_state_action(torch.cat([state, action], -1))), belief)

    def prior(self, belief: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._gaussian(self.prior_net(belief))

    def posterior(self, belief: torch.Tensor, embed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._gaussian(self.posterior_net(torch.cat([belief, embed], -1)))

    def embed(self, images: torch.Tensor) -> torch.Tensor:
        """(..., 3, 64, 64) float -> (..., embed)."""
        lead = images.shape[:-3]
        return self.encoder(images.reshape(-1, *images.shape[-3:])).view(*lead, -1)

    def observe(
        self,
        embeds: torch.Tensor,
        prev_actions: torch.Tensor,
        generator: torch.Generator | None = None,
        start: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> LatentSequence:
        """Filter a chunk: embeds (B, T, E_dim) of o_1..o_T, prev_actions (B, T, A) of a_0..a_{T-1}
        (a_{t-1} leads to o_t), from `start` = (h_0, s_0) (zeros by default)."""
        B, T = embeds.shape[:2]
        belief, state = start if start is not None else self.initial(B, embeds.device)
        out: dict[str, list[torch.Tensor]] = {k: [] for k in ("h", "s", "qm", "qs", "pm", "ps")}
        for t in range(T):
            belief = self.transition(belief, state, prev_actions[:, t])
            pm, ps = self.prior(belief)
            qm, qs = self.posterior(belief, embeds[:, t])
            state = qm + qs * torch.randn(qm.shape, generator=generator, device=qm.device)
            for key, value in zip(out, (belief, state, qm, qs, pm, ps), strict=True):
                out[key].append(value)
        h, s, qm, qs, pm, ps = (torch.stack(v, 1) for v in out.values())
        return LatentSequence(h, s, qm, qs, pm, ps)

    def kl_loss(self, seq: LatentSequence) -> tuple[torch.Tensor, torch.Tensor]:
        """(balanced, free-nats-clamped KL averaged over B and T, the plain KL's mean)."""
        cfg = self.cfg
        q, p = (seq.post_mean, seq.post_std), (seq.prior_mean, seq.prior_std)
        sg = [t.detach() for t in (*q, *p)]
        prior_side = gaussian_kl(sg[0], sg[1], *p)  # trains the prior towards the posterior
        post_side = gaussian_kl(*q, sg[2], sg[3])  # regularises the posterior
        floor = cfg.free_nats
        balanced = cfg.kl_balance * prior_side.clamp_min(floor) + (1 - cfg.kl_balance) * post_side.clamp_min(floor)
        return balanced.mean(), prior_side.detach().mean()

    def loss(
        self,
        images: torch.Tensor,
        prev_actions: torch.Tensor,
        rewards: torch.Tensor,
        costs: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, dict[str, float], LatentSequence]:
        """The negative ELBO of a batch of chunks. images float (B, T, 3, 64, 64) (`preprocess`),
        prev_actions (B, T, A), rewards and costs (B, T) received on arriving at each image."""
        seq = self.observe(self.embed(images), prev_actions, generator)
        feature = seq.features
        recon = self.decoder(feature.flatten(0, 1)).view_as(images)
        image_loss = (recon - images).square().sum((-3, -2, -1)).mean()
        reward_loss = (self.reward_head(feature).squeeze(-1) - rewards).square().mean()
        cost_out = self.cost_head(feature).squeeze(-1)
        if self.cfg.cost_head == "logistic":
            cost_loss = F.binary_cross_entropy_with_logits(cost_out, (costs > 0).to(cost_out.dtype))
        else:
            cost_loss = (cost_out - costs).square().mean()
        kl, plain_kl = self.kl_loss(seq)
        total = image_loss + reward_loss + self.cfg.cost_scale * cost_loss + self.cfg.kl_scale * kl
        metrics = {
            "model/image_loss": float(image_loss.detach()),
            "model/reward_loss": float(reward_loss.detach()),
            "model/cost_loss": float(cost_loss.detach()),
            "model/kl": float(plain_kl),
        }
        return total, metrics, seq


class LatentEnsemble(nn.Module):
    """E one-step models (h_t, s_t, a_t) -> mean of the next posterior state, in one batched MLP."""

    def __init__(self, act_dim: int, cfg: RSSMConfig) -> None:
        super().__init__()
        self.members = cfg.ensemble
        features = cfg.belief + cfg.state + act_dim
        self.net = EnsembleMLP(cfg.ensemble, features, cfg.state, [cfg.ensemble_hidden] * 2, activation="silu")

    def forward(self, belief: torch.Tensor, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(N, D), (N, Z), (N, A) -> (E, N, Z) every member's prediction."""
        x = torch.cat([belief, state, action], -1)
        return self.net(x.unsqueeze(0).expand(self.members, -1, -1))

    def disagreement(self, belief: torch.Tensor, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """u (N,): the variance across members of the predicted next state, mean over Z."""
        return self(belief, state, action).var(0, unbiased=False).mean(-1)

    def loss(self, seq: LatentSequence, prev_actions: torch.Tensor) -> torch.Tensor:
        """Squared error of each member's prediction of the next posterior mean along a chunk: the
        inputs (h_t, s_t, a_t) for t < T, the target q-mean at t + 1, all detached from the model."""
        h, s = seq.beliefs[:, :-1].detach(), seq.states[:, :-1].detach()
        a, target = prev_actions[:, 1:], seq.post_mean[:, 1:].detach()
        pred = self(h.flatten(0, 1), s.flatten(0, 1), a.flatten(0, 1))
        return (pred - target.flatten(0, 1)).square().sum(-1).mean()
