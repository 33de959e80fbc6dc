"""The mixture density network p(w | phi) of OCTNet, in torch.

Architecture (paper, Table I): Dense(width) ReLU, BatchNorm, [Dense(width) ReLU, Dropout] x depth,
Dense(width) ReLU; heads: means (Q*D), scales through exp (Q*D) plus a floor, mixture logits (Q).
Components are products of independent Normal or Laplace distributions (the paper's); the mixture
is a ``torch.distributions.MixtureSameFamily``, whose log_prob is a log-sum-exp (stable).

Beyond the paper, ``rank`` > 0 gives each Normal component a low-rank covariance, diag(s^2) + F F^T
with a factor head F (Q*D*rank; ``torch.distributions.LowRankMultivariateNormal``): the weights of
one trajectory are strongly correlated (a smooth curve moves many neighbouring RBF weights
together), which independent components can only express by shrinking every scale, so their
draws are wiggly where the truth is smooth.

Also beyond the paper, ``image_dim`` > 0 gives the network the window itself as well: the last
H*W inputs are the window's cells (1 = blocked), encoded by a learned convolutional encoder (the
baselines' :class:`~octnet_core.map_encoder.MapEncoder`) into ``image_dim`` numbers that join phi
at the first layer, times the input just before the cells (1: use the image, 0: do not).
:class:`GatedMDN` sends the rows whose flag is 0 to a second network that reads phi alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.special import ndtri
from torch import nn
from torch.distributions import Categorical, Independent, Laplace, LowRankMultivariateNormal, MixtureSameFamily, Normal

from .map_encoder import MapEncoder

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
    # low-rank covariance factors per Normal component; 0: independent (the paper's); > 0 fits better and
    # samples worse (RESULTS.md)
    rank: int = 0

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
        if self.rank < 0 or self.rank and self.distribution != "normal":
            raise ValueError(f"rank must be >= 0, and 0 for Laplace components, got {self.rank} "
                             f"({self.distribution})")


class MDN(nn.Module):
    """phi ``(B, in_dim)`` -> mixture over w ``(B, out_dim)``.

    With ``image_dim`` > 0 the last ``1 + H * W`` of the ``in_dim`` inputs are a flag (1: use the
    image) and the window's cells (``image_shape`` ``(H, W)``, row-major, 1 = blocked); the cells
    are encoded by a convolutional encoder into ``image_dim`` features, multiplied by the flag.
    """

    def __init__(self, config: MDNConfig, in_dim: int, out_dim: int, image_shape: tuple[int, int] | None = None,
                 image_dim: int = 0):
        super().__init__()
        pixels = 1 + int(np.prod(image_shape)) if image_dim else 0  # the flag and the cells
        if image_dim < 0 or image_dim and (image_shape is None or min(image_shape) < 8):
            raise ValueError(f"image_dim must be >= 0, and > 0 only with an image_shape of at least 8 x 8 cells, "
                             f"got {image_dim}, {image_shape}")
        if in_dim - pixels < 1 or out_dim < 1:
            raise ValueError(f"the network needs in_dim (beyond the image's {pixels} inputs) and out_dim >= 1, "
                             f"got {in_dim}, {out_dim}")
        c = config
        self.config, self.in_dim, self.out_dim = c, in_dim, out_dim
        self.image_shape, self.pixels = (tuple(image_shape) if image_dim else None), pixels
        self.image = MapEncoder(image_dim) if image_dim else None
        layers: list[nn.Module] = [nn.Linear(in_dim - pixels + image_dim, c.width), nn.ReLU(),
                                   nn.BatchNorm1d(c.width, eps=c.bn_eps, momentum=c.bn_momentum)]
        for _ in range(c.depth):
            layers += [nn.Linear(c.width, c.width), nn.ReLU(), nn.Dropout(c.dropout)]
        layers += [nn.Linear(c.width, c.width), nn.ReLU()]
        self.body = nn.Sequential(*layers)
        self.mu = nn.Linear(c.width, c.n_components * out_dim)
        self.log_scale = nn.Linear(c.width, c.n_components * out_dim)
        self.logits = nn.Linear(c.width, c.n_components)
        if c.rank:
            self.factor = nn.Linear(c.width, c.n_components * out_dim * c.rank)
            with torch.no_grad():  # start near independent components
                self.factor.weight.mul_(0.1)
                self.factor.bias.zero_()

    def hidden(self, phi: torch.Tensor) -> torch.Tensor:
        """``(B, in_dim)`` inputs -> ``(B, width)``, the last hidden layer (the image encoded first, if any)."""
        if self.image is not None:
            h, w = self.image_shape
            flag = phi[:, -self.pixels:1 - self.pixels]  # (B, 1)
            cells = phi[:, 1 - self.pixels:].reshape(-1, 1, h, w)
            phi = torch.cat([phi[:, :-self.pixels], flag * self.image(cells)], 1)
        return self.body(phi)

    def forward(self, phi: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """-> (logits ``(B, Q)``, means ``(B, Q, D)``, scales ``(B, Q, D)``[, factors ``(B, Q, D, rank)``]).

        The factors only with ``rank`` > 0; every method taking these parameters takes either form.
        """
        h = self.hidden(phi)
        q, d = self.config.n_components, self.out_dim
        mu = self.mu(h).view(-1, q, d)
        # clamp before exp: keeps a diverging step finite and is inactive in normal training
        scale = torch.exp(self.log_scale(h).clamp(-12.0, 8.0)).view(-1, q, d) + self.config.scale_floor
        if self.config.rank:
            return self.logits(h), mu, scale, self.factor(h).view(-1, q, d, self.config.rank)
        return self.logits(h), mu, scale

    def mixture(self, logits: torch.Tensor, mu: torch.Tensor, scale: torch.Tensor,
                factor: torch.Tensor | None = None, temperature: float = 1.0) -> MixtureSameFamily:
        """Return the mixture with these parameters; ``temperature`` multiplies every component's scale."""
        if factor is not None:
            comp = LowRankMultivariateNormal(mu, factor * temperature, (scale * temperature) ** 2)
        else:
            comp = Independent(DISTRIBUTIONS[self.config.distribution](mu, scale * temperature), 1)
        return MixtureSameFamily(Categorical(logits=logits), comp)

    @staticmethod
    def marginal_scale(params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """``(B, Q, D)`` each weight's own standard deviation (with factors: sqrt(s^2 + sum_r F^2))."""
        if len(params) == 3:
            return params[2]
        return torch.sqrt(params[2] ** 2 + (params[3] ** 2).sum(-1))

    def nll(self, phi: torch.Tensor, w: torch.Tensor, owner: torch.Tensor | None = None) -> torch.Tensor:
        """Mean negative log-likelihood of standardised weights ``w`` ``(P, D)``.

        With ``owner`` ``(P,)``, row p of w belongs to map ``owner[p]`` of phi ``(B, in_dim)``: the
        network runs once per map, not once per trajectory (all trajectories of a map share phi).
        """
        params = self(phi)
        if len(params) == 4:
            return -low_rank_log_prob(params, w, owner).mean()
        if owner is not None:
            params = tuple(t[owner] for t in params)
        return -self.mixture(*params).log_prob(w).mean()

    @torch.no_grad()
    def draw(self, params: tuple[torch.Tensor, ...], n: int,
             generator: torch.Generator | None = None, temperature: float | torch.Tensor = 1.0,
             mixture_temperature: float = 1.0, stratified: bool = False, rows: torch.Tensor | None = None,
             uniforms: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Draw weights from the mixtures.

        ``n`` draws for each row of the mixture parameters ``self(phi)`` (computed once, so
        repeated rejection rounds cost no network pass) -> (w ``(B, n, D)``, component ``(B, n)``).

        ``temperature`` multiplies the component scales (a number, or ``(B, Q)``: one per row and
        component); ``mixture_temperature`` divides the mixture
        logits (> 1 flattens the weights towards uniform, spreading draws over more components).
        Both 1: exact draws from the model. Draws use the explicit generator: a seed reproduces them.
        ``stratified``: the components by :func:`stratified_components` (each draw still from the
        mixture; every prefix of a row's draws spread over the components as their weights say).
        ``rows`` ``(B,)`` long: draw for these rows of ``params`` only, the same as drawing from
        ``tuple(t[rows] for t in params)`` without copying their whole mixtures (only the drawn
        components are gathered).
        ``uniforms`` (``(B, n)``, ``(B, n, D [+ rank])``) in (0, 1): the numbers to draw with instead of
        ``generator``'s (a window's own stream, :class:`~octnet_core.streams.KeyedNoise`): draw j's
        component from the first (by the cumulative weights; not with ``stratified``), its noise
        from the second by the inverse CDF.
        """
        logits, mu, scale = params[:3]
        if rows is not None:
            logits = logits[rows]
        b, d = len(logits), mu.shape[-1]
        probs = torch.softmax(logits / mixture_temperature, -1)
        if uniforms is not None:
            if stratified:  # its Sobol points are indexed within a call: a window's draw j would depend on the calls
                raise ValueError("keyed draws (stable_windows) cannot choose components stratified")
            at = torch.from_numpy(np.asarray(uniforms[0], np.float64))
            cdf = torch.cumsum(probs.double(), -1)
            comp = torch.searchsorted(cdf, at.contiguous(), right=True).clamp(max=probs.shape[-1] - 1)
        elif stratified:
            comp = stratified_components(probs, n, generator)
        else:
            comp = torch.multinomial(probs, n, replacement=True, generator=generator)  # (B, n)
        if rows is None:
            idx = comp[..., None].expand(b, n, d)
            m, s = torch.gather(mu, 1, idx), torch.gather(scale, 1, idx)
        else:
            m, s = mu[rows[:, None], comp], scale[rows[:, None], comp]  # (B, n, D), the drawn components only
        if torch.is_tensor(temperature):  # (B, Q) -> (B, n, 1): each draw its component's
            temperature = torch.gather(temperature.to(scale.dtype), 1, comp)[..., None]
        s = s * temperature
        keyed = None if uniforms is None else np.asarray(uniforms[1], np.float64)
        if self.config.distribution == "normal":
            eps = torch.randn(m.shape, generator=generator, dtype=m.dtype) if keyed is None else \
                torch.from_numpy(ndtri(keyed[..., :d])).to(m.dtype)
        else:  # Laplace by inverse CDF of a uniform on (-1/2, 1/2)
            u = torch.rand(m.shape, generator=generator, dtype=m.dtype) - 0.5 if keyed is None else \
                torch.from_numpy(keyed[..., :d] - 0.5).to(m.dtype)
            u = u.clamp(-0.5 + 1e-7, 0.5 - 1e-7)
            eps = -torch.sign(u) * torch.log1p(-2.0 * u.abs())
        w = m + s * eps
        if len(params) == 4:  # + F z, z ~ N(0, I_rank)
            factor = params[3] if rows is None else params[3][rows]
            f = torch.gather(factor, 1, comp[..., None, None].expand(b, n, d, factor.shape[-1]))
            z = torch.randn((b, n, f.shape[-1]), generator=generator, dtype=m.dtype) if keyed is None else \
                torch.from_numpy(ndtri(keyed[..., d:d + f.shape[-1]])).to(m.dtype)
            w = w + temperature * (f @ z[..., None])[..., 0]
        return w, comp


def stratified_components(probs: torch.Tensor, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """Choose ``n`` components per row of mixture weights ``probs`` ``(B, Q)`` -> ``(B, n)`` indices.

    Randomised quasi-Monte Carlo: draw j takes the component whose share of the cumulative
    weights holds ``(u + v_j) mod 1``, with v the one-dimensional Sobol sequence (torch's
    ``SobolEngine``, unscrambled: base-2 points whose every prefix is spread evenly over [0, 1))
    and u one uniform per row. Each draw alone is a draw from ``probs`` (``(u + v_j) mod 1`` is
    uniform), but the first k draws of a row fall on component q ``k * probs[q]`` times to within
    about log2(k) (the sequence's discrepancy), for every k: a component of weight 0.05 is missed
    by 20 draws 15 % of the time, against ``0.95 ** 20`` = 36 % for independent draws
    (``torch.multinomial``).
    """
    b, q = probs.shape
    u = torch.rand((b, 1), generator=generator, dtype=torch.float64)
    v = torch.quasirandom.SobolEngine(1).draw(n, dtype=torch.float64)[:, 0]  # (n,)
    at = torch.remainder(u + v[None], 1.0)  # (B, n) in [0, 1)
    cdf = torch.cumsum(probs.double(), -1)
    return torch.searchsorted(cdf, at, right=True).clamp(max=q - 1)


def low_rank_log_prob(params: tuple[torch.Tensor, ...], w: torch.Tensor, owner: torch.Tensor | None = None
                      ) -> torch.Tensor:
    """``(P,)`` log p(w) under mixtures of low-rank Normals ``(logits, mu, scale, factor)`` of B maps.

    The same density as :meth:`MDN.mixture`'s ``LowRankMultivariateNormal`` components, with the
    capacitance matrix I + F^T D^-1 F factorised once per map and component, not once per
    trajectory (the Woodbury identity); ``owner`` ``(P,)`` as in :meth:`MDN.nll`.
    """
    logits, mu, scale, factor = params
    d, r = factor.shape[-2:]
    dinv = scale ** -2  # (B, Q, D)
    ft_dinv = factor.transpose(-1, -2) * dinv[..., None, :]  # (B, Q, r, D)
    low = torch.linalg.cholesky(torch.eye(r, dtype=mu.dtype) + ft_dinv @ factor)  # (B, Q, r, r)
    logdet = 2.0 * torch.log(scale).sum(-1) + 2.0 * torch.log(torch.diagonal(low, dim1=-2, dim2=-1)).sum(-1)
    a = torch.linalg.solve_triangular(low, ft_dinv, upper=False)  # (B, Q, r, D): L^-1 F^T D^-1
    if owner is not None:
        logits, mu, dinv, a, logdet = logits[owner], mu[owner], dinv[owner], a[owner], logdet[owner]
    res = w[:, None, :] - mu  # (P, Q, D)
    v = (a @ res[..., None])[..., 0]  # (P, Q, r)
    maha = (res * res * dinv).sum(-1) - (v * v).sum(-1)
    comp = -0.5 * (d * math.log(2.0 * math.pi) + logdet + maha)
    return torch.logsumexp(torch.log_softmax(logits, -1) + comp, -1)


def same_layers(a: MDNConfig, b: MDNConfig) -> bool:
    """Whether networks of configs ``a`` and ``b`` have the same layers and outputs (their dropout aside)."""
    return replace(a, dropout=0.0) == replace(b, dropout=0.0)


class EnsembleMDN(nn.Module):
    """Networks of one architecture trained apart (other seeds), as one mixture of all their components.

    A deep ensemble (Lakshminarayanan et al. 2017) of mixture density networks is again a mixture:
    the members' mixtures with equal weights, ``(1 / E) sum_e p_e(w | phi)``, so its outputs are the
    members' components side by side, ``(B, E * Q, ...)``, each member's logits normalised and
    shifted by ``-log E``. Every user of a network's parameters (the draws, the symmetry average,
    the NLL, the completions' mixtures) takes it as it takes one network with E * Q components.
    """

    def __init__(self, members: list[MDN]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least two networks, got {len(members)}")
        if any(isinstance(m, EnsembleMDN) for m in members):
            raise ValueError("an ensemble's members are single networks: give an ensemble's own members instead")
        first = members[0]
        for m in members[1:]:
            if not same_layers(m.config, first.config) or (m.in_dim, m.out_dim, m.pixels, m.image_shape) != (
                    first.in_dim, first.out_dim, first.pixels, first.image_shape):
                raise ValueError("the members of an ensemble must have one architecture, inputs and outputs")
        self.members = nn.ModuleList(members)
        self.config, self.in_dim, self.out_dim = first.config, first.in_dim, first.out_dim
        self.pixels, self.image_shape, self.image = first.pixels, first.image_shape, first.image
        self.copies = len(members)  # of a single network's components

    def forward(self, phi: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """As :meth:`MDN.forward`, with the members' E * Q components (each member's Q together)."""
        outs = [m(phi) for m in self.members]
        logits = torch.cat([torch.log_softmax(o[0], -1) for o in outs], 1) - math.log(len(outs))
        return (logits, *(torch.cat([o[i] for o in outs], 1) for i in range(1, len(outs[0]))))

    mixture = MDN.mixture
    marginal_scale = staticmethod(MDN.marginal_scale)
    nll = MDN.nll
    draw = MDN.draw


class GatedMDN(nn.Module):
    """Two networks behind one input: ``seen`` reads phi and the window's cells, ``unseen`` phi alone.

    Rows of ``(B, in_dim)`` inputs (``seen``'s: S_H, the image flag, the cells) whose image flag is 1
    (windows as like a reference as the training maps are) go to ``seen``, the others (a real
    building's windows, mostly) to ``unseen``, with the flag and the cells cut off; the
    outputs are put back in row order, so the gate is invisible to every user of the parameters.
    Both networks must have the same mixture and layers (``MDNConfig`` but for its dropout, which
    has no parameters and acts only in training) and outputs.
    """

    def __init__(self, seen: MDN, unseen: MDN):
        super().__init__()
        if seen.image is None or unseen.image is not None:
            raise ValueError("a gated network needs a seen network with an image and an unseen one without")
        if not same_layers(seen.config, unseen.config) or seen.out_dim != unseen.out_dim \
                or unseen.in_dim != seen.in_dim - seen.pixels:
            raise ValueError(f"the unseen network must have the seen one's mixture and outputs and read its phi: "
                             f"{unseen.config} -> {unseen.out_dim} from {unseen.in_dim} against {seen.config} -> "
                             f"{seen.out_dim} from {seen.in_dim - seen.pixels}")
        self.seen, self.unseen = seen, unseen
        self.config, self.in_dim, self.out_dim, self.pixels = seen.config, seen.in_dim, seen.out_dim, seen.pixels
        # an ensemble of seen networks has E x the components: the unseen one's, repeated E times, are the same
        # mixture (softmax of logits repeated E times gives each copy 1 / E of its weight)
        seen_copies, unseen_copies = getattr(seen, "copies", 1), getattr(unseen, "copies", 1)
        if seen_copies % unseen_copies:
            raise ValueError(f"the seen network's {seen_copies} ensemble members cannot be matched by repeating the "
                             f"unseen one's {unseen_copies}")
        self.copies = seen_copies  # the output's components: the seen network's, a multiple of Q
        self._repeat = seen_copies // unseen_copies  # how often the unseen network's components are repeated

    def forward(self, phi: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """As :meth:`MDN.forward`, each row from the network its image flag picks."""
        use = phi[:, -self.pixels] > 0.5  # (B,) the image flag
        if bool(use.all()):
            return self.seen(phi)
        if not bool(use.any()):
            return self._unseen(phi[:, :-self.pixels])
        a, b = self.seen(phi[use]), self._unseen(phi[~use, :-self.pixels])
        out = tuple(torch.empty((len(phi), *t.shape[1:]), dtype=t.dtype) for t in a)
        for o, x, y in zip(out, a, b):
            o[use], o[~use] = x, y
        return out

    def _unseen(self, phi: torch.Tensor) -> tuple[torch.Tensor, ...]:
        out = self.unseen(phi)
        if self._repeat == 1:
            return out
        return tuple(t.repeat(1, self._repeat, *([1] * (t.dim() - 2))) for t in out)

    def mixture(self, *args, **kwargs) -> MixtureSameFamily:
        return self.seen.mixture(*args, **kwargs)

    marginal_scale = staticmethod(MDN.marginal_scale)
    nll = MDN.nll

    def draw(self, *args, **kwargs) -> tuple[torch.Tensor, torch.Tensor]:
        return self.seen.draw(*args, **kwargs)
