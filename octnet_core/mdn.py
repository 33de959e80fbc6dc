"""The mixture density network p(w | phi) of OCTNet, in torch.

Architecture (paper, Table I): Dense(width) ReLU, BatchNorm, [Dense(width) ReLU, Dropout] x depth,
Dense(width) ReLU; heads: means (Q*D), scales through exp (Q*D) plus a floor, mixture logits (Q).
Components are products of independent Normal or Laplace distributions; the mixture is a
``torch.distributions.MixtureSameFamily``, whose log_prob is a log-sum-exp (stable).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.distributions import Categorical, Independent, Laplace, MixtureSameFamily, Normal

DISTRIBUTIONS = {"normal": Normal, "laplace": Laplace}


@dataclass(frozen=True)
class MDNConfig:
    """Hyper-parameters of the mixture density network.

    Hyper-parameters of the network (its input and output sizes come from the data: N
    reference maps in, 2M weights out). The defaults are OCTNet's shipped recipe's.
    """

    n_components: int = 60
    width: int = 500
    depth: int = 3  # dropout blocks between the BatchNorm and the last hidden layer
    dropout: float = 0.25
    distribution: str = "normal"
    scale_floor: float = 1e-3  # in standardised weight units
    bn_eps: float = 1e-3
    bn_momentum: float = 0.01

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got '{self.distribution}'")
        for name in ("n_components", "width"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.depth < 0 or not 0 <= self.dropout < 1:
            raise ValueError("depth must be >= 0 and dropout in [0, 1)")
        if not (self.scale_floor > 0 and self.bn_eps > 0 and 0 < self.bn_momentum <= 1):
            raise ValueError("scale_floor and bn_eps must be > 0, bn_momentum in (0, 1]")


class MDN(nn.Module):
    """phi ``(B, in_dim)`` -> mixture over w ``(B, out_dim)``."""

    def __init__(self, config: MDNConfig, in_dim: int, out_dim: int):
        super().__init__()
        if in_dim < 1 or out_dim < 1:
            raise ValueError(f"the network needs in_dim and out_dim >= 1, got {in_dim}, {out_dim}")
        c = config
        self.config, self.in_dim, self.out_dim = c, in_dim, out_dim
        layers: list[nn.Module] = [nn.Linear(in_dim, c.width), nn.ReLU(),
                                   nn.BatchNorm1d(c.width, eps=c.bn_eps, momentum=c.bn_momentum)]
        for _ in range(c.depth):
            layers += [nn.Linear(c.width, c.width), nn.ReLU(), nn.Dropout(c.dropout)]
        layers += [nn.Linear(c.width, c.width), nn.ReLU()]
        self.body = nn.Sequential(*layers)
        self.mu = nn.Linear(c.width, c.n_components * out_dim)
        self.log_scale = nn.Linear(c.width, c.n_components * out_dim)
        self.logits = nn.Linear(c.width, c.n_components)

    def forward(self, phi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> (logits ``(B, Q)``, means ``(B, Q, D)``, scales ``(B, Q, D)``)."""
        h = self.body(phi)
        q, d = self.config.n_components, self.out_dim
        mu = self.mu(h).view(-1, q, d)
        # clamp before exp: keeps a diverging step finite and is inactive in normal training
        scale = torch.exp(self.log_scale(h).clamp(-12.0, 8.0)).view(-1, q, d) + self.config.scale_floor
        return self.logits(h), mu, scale

    def mixture(self, logits: torch.Tensor, mu: torch.Tensor, scale: torch.Tensor,
                temperature: float = 1.0) -> MixtureSameFamily:
        """Return the mixture with these parameters; ``temperature`` multiplies every component's scale."""
        comp = Independent(DISTRIBUTIONS[self.config.distribution](mu, scale * temperature), 1)
        return MixtureSameFamily(Categorical(logits=logits), comp)

    def nll(self, phi: torch.Tensor, w: torch.Tensor, owner: torch.Tensor | None = None) -> torch.Tensor:
        """Mean negative log-likelihood of standardised weights ``w`` ``(P, D)``.

        With ``owner`` ``(P,)``, row p of w belongs to map ``owner[p]`` of phi ``(B, in_dim)``: the
        network runs once per map, not once per trajectory (all trajectories of a map share phi).
        """
        logits, mu, scale = self(phi)
        if owner is not None:
            logits, mu, scale = logits[owner], mu[owner], scale[owner]
        return -self.mixture(logits, mu, scale).log_prob(w).mean()

    @torch.no_grad()
    def draw(self, params: tuple[torch.Tensor, torch.Tensor, torch.Tensor], n: int,
             generator: torch.Generator | None = None, temperature: float = 1.0,
             mixture_temperature: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw weights from the mixtures.

        ``n`` draws for each row of the mixture parameters ``self(phi)`` (computed once, so
        repeated rejection rounds cost no network pass) -> (w ``(B, n, D)``, component ``(B, n)``).

        ``temperature`` multiplies the component scales; ``mixture_temperature`` divides the mixture
        logits (> 1 flattens the weights towards uniform, spreading draws over more components).
        Both 1: exact draws from the model. Draws use the explicit generator: a seed reproduces them.
        """
        logits, mu, scale = params
        b, q, d = mu.shape
        probs = torch.softmax(logits / mixture_temperature, -1)
        comp = torch.multinomial(probs, n, replacement=True, generator=generator)  # (B, n)
        idx = comp[..., None].expand(b, n, d)
        m = torch.gather(mu, 1, idx)
        s = torch.gather(scale, 1, idx) * temperature
        if self.config.distribution == "normal":
            eps = torch.randn(m.shape, generator=generator, dtype=m.dtype)
        else:  # Laplace by inverse CDF of a uniform on (-1/2, 1/2)
            u = torch.rand(m.shape, generator=generator, dtype=m.dtype) - 0.5
            u = u.clamp(-0.5 + 1e-7, 0.5 - 1e-7)
            eps = -torch.sign(u) * torch.log1p(-2.0 * u.abs())
        return m + s * eps, comp
