"""The CVAE baseline of the paper: RBF weights through a 100-d latent, conditioned on the map image.

Encoder q(z | w, map) and decoder p(w | z, map) share one convolutional map encoding; the decoder
has five dense layers and a learned per-dimension output scale (Gaussian likelihood); training
maximises the ELBO with the reparametrisation trick (Kingma & Welling 2014; Sohn et al. 2015),
Adam lr 1e-3. Generation draws z from the N(0, I) prior and takes the decoder's mean.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import nn

from .conditional import WeightGenerator, check_positive, mlp, start_training, training_info
from .datasets import Environment
from .map_encoder import MapEncoder
from .training import Log, gradient_step, train_loop


@dataclass(frozen=True)
class CVAEConfig:
    latent: int = 100
    hidden: int = 256
    map_dim: int = 128
    steps: int = 6000
    lr: float = 1e-3
    maps_per_batch: int = 32
    trajectories_per_map: int = 8
    n_basis: int = 20
    ridge: float = 1e-3
    seed: int = 0

    def __post_init__(self) -> None:
        check_positive(self, ("latent", "hidden", "map_dim", "steps", "lr", "maps_per_batch", "trajectories_per_map",
                              "n_basis"))
        if self.ridge < 0:
            raise ValueError("ridge must be >= 0")


class CVAENetwork(nn.Module):
    def __init__(self, c: CVAEConfig, out_dim: int):
        super().__init__()
        self.latent = c.latent
        self.map = MapEncoder(c.map_dim)
        self.q = mlp([out_dim + c.map_dim, c.hidden, c.hidden, 2 * c.latent])
        self.p = mlp([c.latent + c.map_dim] + [c.hidden] * 4 + [out_dim])  # five dense layers
        self.log_sigma = nn.Parameter(torch.zeros(out_dim))

    def loss(self, images: torch.Tensor, local: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """Return the negative ELBO of a batch.

        Negative ELBO per trajectory (nats) of standardised weights ``w`` ``(B, 2M)``; row b
        belongs to map ``local[b]`` of ``images`` ``(m, 1, H, W)``.
        """
        c = self.map(images)[local]
        mu, log_var = self.q(torch.cat([w, c], dim=1)).chunk(2, dim=1)
        log_var = log_var.clamp(-12, 8)
        z = mu + torch.exp(0.5 * log_var) * torch.randn_like(mu)  # reparametrisation
        mean = self.p(torch.cat([z, c], dim=1))
        nll = (0.5 * ((w - mean) / torch.exp(self.log_sigma)) ** 2 + self.log_sigma
               + 0.5 * math.log(2 * math.pi)).sum(dim=1)
        kl = 0.5 * (mu ** 2 + log_var.exp() - 1 - log_var).sum(dim=1)
        return (nll + kl).mean()

    def condition(self, images: torch.Tensor) -> torch.Tensor:
        """Map images ``(K, 1, H, W)`` -> encodings ``(K, map_dim)``."""
        return self.map(images)

    @property
    def decoder(self) -> nn.Sequential:
        """From ``cat([z, condition])`` to standardised weights."""
        return self.p


class CVAEModel(WeightGenerator):
    method = "cvae"
    config_type = CVAEConfig

    @classmethod
    def build(cls, config: CVAEConfig, out_dim: int) -> nn.Module:
        return CVAENetwork(config, out_dim)


def fit_cvae(train_envs: list[Environment], val_envs: list[Environment] | None = None,
             config: CVAEConfig = CVAEConfig(), progress: bool = True, log: Log = print,
             checkpoint=None) -> CVAEModel:
    """Train the CVAE on the training maps' trajectories (``val_envs`` unused)."""
    t0 = time.perf_counter()
    rng, data = start_training(train_envs, config)
    net = CVAENetwork(config, data.z.shape[1])
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.steps)
    log(f"CVAE: {len(train_envs)} maps, {len(data.z)} trajectories, w {data.z.shape[1]}-d, {config.steps} steps")

    def step(i: int) -> dict[str, float]:
        loss = net.loss(*data.batch(rng, config.maps_per_batch, config.trajectories_per_map))
        return {"neg_elbo": gradient_step(loss, opt, net.parameters(), sched)}

    def model(history: list[dict]) -> CVAEModel:
        info = training_info(train_envs, history, time.perf_counter() - t0)
        return CVAEModel(config, net, data.w_mean, data.w_std, train_envs[0].map.shape, info)

    save = (lambda history: model(history).save(checkpoint)) if checkpoint else None
    net.train()
    history, _ = train_loop(step, config.steps, 200, name="CVAE", checkpoint=save, progress=progress, log=log)
    return model(history)
