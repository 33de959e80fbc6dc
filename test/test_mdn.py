import math

import pytest
import torch

from octnet_core.mdn import MDN, MDNConfig, stratified_components


def _net(dist, **kw):
    torch.manual_seed(0)
    return MDN(MDNConfig(n_components=3, width=16, depth=1, distribution=dist, **kw), 6, 4).eval()


@pytest.mark.parametrize("dist", ["normal", "laplace"])
def test_nll_equals_a_hand_written_mixture(dist):
    net = _net(dist)
    phi, w = torch.randn(5, 6), torch.randn(5, 4)
    logits, mu, scale = net(phi)
    if dist == "normal":
        comp = (-0.5 * ((w[:, None] - mu) / scale) ** 2 - torch.log(scale) - 0.5 * math.log(2 * math.pi)).sum(-1)
    else:
        comp = (-(w[:, None] - mu).abs() / scale - torch.log(2 * scale)).sum(-1)
    want = -torch.logsumexp(torch.log_softmax(logits, -1) + comp, -1).mean()
    assert torch.allclose(net.nll(phi, w), want, atol=1e-5)
    # grouped form: rows of w owned by maps of phi
    owner = torch.tensor([0, 0, 1, 2, 2])
    assert torch.allclose(net.nll(phi[:3], w, owner), net.nll(phi[owner], w), atol=1e-6)


def test_nll_is_finite_far_from_every_component():
    net = _net("normal")
    assert torch.isfinite(net.nll(torch.randn(4, 6), torch.full((4, 4), 1e4)))


@pytest.mark.parametrize("dist", ["normal", "laplace"])
def test_sampling_is_seeded_and_matches_the_component_spread(dist):
    net = _net(dist)
    phi = torch.randn(1, 6)
    a, ca = net.draw(net(phi), 20000, torch.Generator().manual_seed(1))
    b, cb = net.draw(net(phi), 20000, torch.Generator().manual_seed(1))
    assert torch.equal(a, b) and torch.equal(ca, cb)
    with torch.no_grad():
        logits, mu, scale = net(phi)
    k = int(ca[0].bincount().argmax())
    x = a[0][ca[0] == k]
    assert torch.allclose(x.mean(0), mu[0, k], atol=float(0.1 * scale[0, k].max()) + 0.02)
    spread = x.std(0) if dist == "normal" else (x - mu[0, k]).abs().mean(0)  # sigma, or Laplace b
    assert torch.allclose(spread, scale[0, k], rtol=0.15)
    freq = ca[0].bincount(minlength=3).float() / 20000
    assert torch.allclose(freq, torch.softmax(logits[0], -1), atol=0.02)
    cold, _ = net.draw(net(phi), 20000, torch.Generator().manual_seed(1), temperature=0.5)
    assert float((cold[0] - mu[0, ca[0]]).abs().mean()) == pytest.approx(
        0.5 * float((a[0] - mu[0, ca[0]]).abs().mean()), rel=1e-4)


@pytest.mark.parametrize("dist", ["normal", "laplace"])
def test_a_temperature_per_component_scales_each_components_draws_by_its_own(dist):
    net = _net(dist)
    phi = torch.randn(2, 6)
    with torch.no_grad():
        params = net(phi)
    a, ca = net.draw(params, 4000, torch.Generator().manual_seed(3), temperature=0.5)
    b, cb = net.draw(params, 4000, torch.Generator().manual_seed(3), temperature=torch.full((2, 3), 0.5))
    assert torch.equal(ca, cb) and torch.allclose(a, b)  # a constant tensor is the number
    t = torch.tensor([[0.25, 1.0, 0.5], [2.0, 0.25, 1.0]])
    c, cc = net.draw(params, 4000, torch.Generator().manual_seed(3), temperature=t)
    base, _ = net.draw(params, 4000, torch.Generator().manual_seed(3))  # temperature 1, the same noise
    assert torch.equal(cc, ca)  # the components are chosen as before: only the spread changes
    mu = torch.gather(params[1], 1, cc[..., None].expand(-1, -1, 4))
    # each draw's offset from its mean is its own component's temperature times the same noise's
    assert torch.allclose(c - mu, torch.gather(t, 1, cc)[..., None] * (base - mu), atol=1e-5)


@pytest.mark.parametrize("dist, rank", [("normal", 0), ("laplace", 0), ("normal", 2)])
def test_drawing_for_some_rows_is_drawing_from_those_rows_mixtures(dist, rank):
    net = _net(dist, rank=rank)
    with torch.no_grad():
        params = net(torch.randn(5, 6))
    rows = torch.tensor([3, 0, 3])
    t = torch.rand(3, 3) + 0.5
    a, ca = net.draw(params, 50, torch.Generator().manual_seed(4), temperature=t, rows=rows)
    b, cb = net.draw(tuple(p[rows] for p in params), 50, torch.Generator().manual_seed(4), temperature=t)
    assert torch.equal(ca, cb) and torch.equal(a, b)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="distribution"):
        MDNConfig(distribution="cauchy")
    with pytest.raises(ValueError, match="n_components"):
        MDNConfig(n_components=0)


def test_mixture_temperature_flattens_component_frequencies():
    net = _net("normal")
    phi = torch.randn(1, 6)
    with torch.no_grad():
        probs = torch.softmax(net(phi)[0][0], -1)
    _, c1 = net.draw(net(phi), 30000, torch.Generator().manual_seed(2))
    _, cu = net.draw(net(phi), 30000, torch.Generator().manual_seed(2), mixture_temperature=1e6)
    f1 = c1[0].bincount(minlength=3).float() / 30000
    fu = cu[0].bincount(minlength=3).float() / 30000
    assert torch.allclose(f1, probs, atol=0.02)
    assert torch.allclose(fu, torch.full((3,), 1 / 3), atol=0.02)


def test_low_rank_components_nll_and_draws_match_their_covariance():
    net = _net("normal", rank=2)
    with torch.no_grad():  # factors large enough that the correlations show
        net.factor.weight.mul_(30.0)
        net.factor.bias.normal_(0.0, 0.5)
    phi, w = torch.randn(5, 6), torch.randn(5, 4)
    with torch.no_grad():
        logits, mu, scale, factor = net(phi)
    assert factor.shape == (5, 3, 4, 2)
    cov = torch.diag_embed(scale ** 2) + factor @ factor.transpose(-1, -2)  # (B, Q, D, D)
    comp = torch.distributions.MultivariateNormal(mu, covariance_matrix=cov).log_prob(w[:, None])
    want = -torch.logsumexp(torch.log_softmax(logits, -1) + comp, -1).mean()
    assert torch.allclose(net.nll(phi, w), want, atol=1e-4)
    x, c = net.draw(net(phi[:1]), 40000, torch.Generator().manual_seed(3))
    k = int(c[0].bincount().argmax())
    got = torch.cov((x[0][c[0] == k]).T)
    assert torch.allclose(got, cov[0, k], atol=0.1 * float(cov[0, k].diagonal().max()))
    with torch.no_grad():
        marginal = net.marginal_scale(net(phi))
    assert torch.allclose(marginal, cov.diagonal(dim1=-2, dim2=-1).sqrt(), atol=1e-5)
    with pytest.raises(ValueError, match="rank"):
        MDNConfig(rank=2, distribution="laplace")


def test_low_rank_nll_grouped_by_map_equals_torchs_density():
    net = _net("normal", rank=3)
    phi, w = torch.randn(3, 6), torch.randn(5, 4)
    owner = torch.tensor([0, 0, 1, 2, 2])
    with torch.no_grad():
        want = -net.mixture(*(t[owner] for t in net(phi))).log_prob(w).mean()
        assert torch.allclose(net.nll(phi, w, owner), want, atol=1e-5)


def test_a_gated_network_takes_a_phi_network_of_other_dropout_only():
    from octnet_core.mdn import GatedMDN

    cfg = MDNConfig(n_components=3, width=16, depth=1, dropout=0.25)
    seen = MDN(cfg, 6 + 1 + 64, 4, (8, 8), 5)  # phi 6, the flag, 8 x 8 cells
    GatedMDN(seen, MDN(MDNConfig(n_components=3, width=16, depth=1, dropout=0.0), 6, 4))  # no parameters differ
    for other in (MDNConfig(n_components=3, width=32, depth=1, dropout=0.25), MDNConfig(n_components=4, width=16,
                                                                                           depth=1, dropout=0.25)):
        with pytest.raises(ValueError, match="mixture and outputs"):
            GatedMDN(seen, MDN(other, 6, 4))


def test_stratified_components_are_mixture_draws_whose_every_prefix_follows_the_weights():
    probs = torch.tensor([[0.5, 0.3, 0.15, 0.05], [0.05, 0.05, 0.1, 0.8]])
    rows = probs.repeat(5000, 1)  # (10000, 4)
    comp = stratified_components(rows, 40, torch.Generator().manual_seed(3))  # (10000, 40)
    assert torch.equal(comp, stratified_components(rows, 40, torch.Generator().manual_seed(3)))  # seeded
    for j in (0, 7, 39):  # each draw alone is a draw from its row's weights
        for r in range(2):
            freq = comp[r::2, j].bincount(minlength=4).double() / 5000
            assert torch.allclose(freq, probs[r].double(), atol=0.025), (j, r, freq)
    # every prefix k holds each component k * p times, to within the sequence's discrepancy
    counts = torch.nn.functional.one_hot(comp, 4).cumsum(1).double()  # (10000, 40, 4)
    k = torch.arange(1, 41, dtype=torch.float64)[None, :, None]
    assert float((counts - k * rows.double()[:, None, :]).abs().max()) <= 3.0
    iid = torch.multinomial(rows, 40, replacement=True, generator=torch.Generator().manual_seed(3))
    iid_counts = torch.nn.functional.one_hot(iid, 4).cumsum(1).double()
    assert float((iid_counts - k * rows.double()[:, None, :]).abs().max()) > 5.0  # independent draws do not
    # through the network: its draws with the components so chosen, at their frequencies
    net = _net("normal")
    phi = torch.randn(1, 6)
    with torch.no_grad():
        weights = torch.softmax(net(phi)[0][0], -1)
    w, c = net.draw(net(phi), 30000, torch.Generator().manual_seed(4), stratified=True)
    assert w.shape[:2] == (1, 30000) and torch.isfinite(w).all()
    assert torch.allclose(c[0].bincount(minlength=3).float() / 30000, weights, atol=1e-3)
