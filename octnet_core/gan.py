"""The GAN baseline of the paper: RBF weights generated from a 100-d latent and the map image.

Generator: the map's convolutional encoding concatenated with z ~ N(0, I) (100-d), five dense
layers to the 2M weights. Critic: its own convolutional encoding of the map with the weights,
dense layers to a score. Recipe: WGAN-GP (Gulrajani et al. 2017), the usual stable choice for
small tabular GANs: 5 critic steps per generator step, gradient penalty 10 on the weights
(the condition is held fixed), Adam lr 1e-4, betas (0.5, 0.9).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import torch
from torch import nn

from .conditional import WeightGenerator, check_positive, mlp, start_training, training_info
from .datasets import Environment
from .map_encoder import MapEncoder
from .training import Log, train_loop


@dataclass(frozen=True)
class GANConfig:
    latent: int = 100
    hidden: int = 256
    map_dim: int = 128
    steps: int = 2000  # generator steps
    critic_steps: int = 5
    gradient_penalty: float = 10.0
    lr: float = 1e-4
    maps_per_batch: int = 32
    trajectories_per_map: int = 8
    n_basis: int = 20
    ridge: float = 1e-3
    seed: int = 0

    def __post_init__(self) -> None:
        check_positive(self, ("latent", "hidden", "map_dim", "steps", "critic_steps", "lr", "maps_per_batch",
                              "trajectories_per_map", "n_basis"))
        if self.gradient_penalty < 0 or self.ridge < 0:
            raise ValueError("gradient_penalty and ridge must be >= 0")


class GANNetwork(nn.Module):
    def __init__(self, c: GANConfig, out_dim: int):
        super().__init__()
        self.latent = c.latent
        self.g_map = MapEncoder(c.map_dim)
        self.g = mlp([c.latent + c.map_dim] + [c.hidden] * 4 + [out_dim])  # five dense layers
        self.d_map = MapEncoder(c.map_dim)
        self.d = mlp([out_dim + c.map_dim, c.hidden, c.hidden, 1])

    def decode(self, enc: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Decode generator map encodings ``(B, map_dim)`` and latents ``(B, latent)`` to standardised weights."""
        return self.g(torch.cat([z, enc], dim=1))

    def score(self, enc: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """Critic's map encodings ``(B, map_dim)`` and weights ``(B, 2M)`` -> scores ``(B,)``."""
        return self.d(torch.cat([w, enc], dim=1))[:, 0]

    def condition(self, images: torch.Tensor) -> torch.Tensor:
        """Map images ``(K, 1, H, W)`` -> the generator's encodings ``(K, map_dim)``."""
        return self.g_map(images)

    @property
    def decoder(self) -> nn.Sequential:
        """From ``cat([z, condition])`` to standardised weights."""
        return self.g


class GANModel(WeightGenerator):
    method = "gan"
    config_type = GANConfig

    @classmethod
    def build(cls, config: GANConfig, out_dim: int) -> nn.Module:
        return GANNetwork(config, out_dim)


def fit_gan(train_envs: list[Environment], val_envs: list[Environment] | None = None,
            config: GANConfig = GANConfig(), progress: bool = True, log: Log = print,
            checkpoint=None) -> GANModel:
    """Train the GAN baseline.

    Train the conditional WGAN-GP on the training maps' trajectories (``val_envs`` unused:
    a GAN has no likelihood to validate).
    """
    t0 = time.perf_counter()
    rng, data = start_training(train_envs, config)
    net = GANNetwork(config, data.z.shape[1])
    g_params = list(net.g_map.parameters()) + list(net.g.parameters())
    d_params = list(net.d_map.parameters()) + list(net.d.parameters())
    g_opt = torch.optim.Adam(g_params, lr=config.lr, betas=(0.5, 0.9))
    d_opt = torch.optim.Adam(d_params, lr=config.lr, betas=(0.5, 0.9))
    log(f"GAN: {len(train_envs)} maps, {len(data.z)} trajectories, w {data.z.shape[1]}-d, "
        f"{config.steps} generator steps")

    def step(i: int) -> dict[str, float]:
        for _ in range(config.critic_steps):  # the critic's inner loop
            img, local, real = data.batch(rng, config.maps_per_batch, config.trajectories_per_map)
            with torch.no_grad():
                fake = net.decode(net.g_map(img)[local], torch.randn(len(local), config.latent))
            enc = net.d_map(img)[local]
            a = torch.rand(len(local), 1)
            mix = (a * real + (1 - a) * fake).requires_grad_(True)
            grad, = torch.autograd.grad(net.score(enc, mix).sum(), mix, create_graph=True)
            gp = ((grad.norm(dim=1) - 1) ** 2).mean()
            d_loss = net.score(enc, fake).mean() - net.score(enc, real).mean() + config.gradient_penalty * gp
            d_opt.zero_grad()
            d_loss.backward()
            d_opt.step()
        img, local, _ = data.batch(rng, config.maps_per_batch, config.trajectories_per_map)
        fake = net.decode(net.g_map(img)[local], torch.randn(len(local), config.latent))
        g_loss = -net.score(net.d_map(img)[local], fake).mean()
        g_opt.zero_grad()
        g_loss.backward()
        g_opt.step()
        return {"critic_loss": float(d_loss.detach()), "generator_loss": float(g_loss.detach())}

    def model(history: list[dict]) -> GANModel:
        info = training_info(train_envs, history, time.perf_counter() - t0)
        return GANModel(config, net, data.w_mean, data.w_std, train_envs[0].map.shape, info)

    save = (lambda history: model(history).save(checkpoint)) if checkpoint else None
    net.train()
    history, _ = train_loop(step, config.steps, 100, name="GAN", checkpoint=save, progress=progress, log=log)
    return model(history)
