"""Training OCTNet: :func:`fit_octnet` and what only training needs.

The references and their features, the feature floor, the image gate, the whitened target units
and the gradient loop's set-up; the model it returns is :class:`~octnet_core.octnet.OCTNet`.
"""
from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
import torch

from .datasets import Environment, augment
from .embedding import RBFEmbedding
from .errors import DatasetError, ModelFileError
from .features import HausdorffEncoder, similarity
from .mdn import MDN, GatedMDN, same_layers
from .octnet import OCTNet, OCTNetConfig, TargetUnits, lifted, with_cells
from .scenes import is_zoomed, scene_of
from .training import Log, MapBatches, gradient_step, train_loop

def image_gate(nearest: np.ndarray, quantile: float, margin: float, length_scale: float) -> float:
    """Return the S_H a window's largest entry must reach for its image to be read.

    ``nearest`` ``(N,)``: the training maps' S_H to their nearest other reference. Its ``quantile``,
    as a mean Hausdorff distance delta_H (cells), plus ``margin`` cells, back as S_H:
    ``exp(-(delta_q + margin)^2 / (2 l_H))``.
    """
    s = float(np.quantile(np.asarray(nearest, dtype=np.float64), quantile))
    delta = np.sqrt(-2.0 * length_scale * np.log(min(max(s, 1e-300), 1.0)))
    return float(similarity(delta + margin, length_scale))


def nearest_other_similarity(phi_refs: np.ndarray, source: np.ndarray) -> np.ndarray:
    """Each reference's largest S_H to a reference of another source map ``(N,)``, from ``(N, N)`` phi."""
    return np.where(source[:, None] == source[None, :], 0.0, phi_refs).max(axis=1)


def _without_own_scene(phi: torch.Tensor, rows: list[str], refs: list[str], floor: float,
                       blocks: int = 1) -> torch.Tensor:
    """Zero each scene window's entries for references of its own scene (ids ``<scene>@..``), then lift it.

    ``phi`` ``(R, N)`` of training rows ``rows`` against references ``refs`` (ids); other rows are
    returned as they are. The lifted rows are the features a window of an unseen building gets.
    """
    row_scene = np.array([scene_of(i) for i in rows])
    ref_scene = np.array([scene_of(i) for i in refs])
    same = (row_scene[:, None] == ref_scene[None, :]) & (row_scene[:, None] != "")
    if not same.any():
        return phi
    masked = phi.masked_fill(torch.from_numpy(np.tile(same, (1, blocks))), 0.0).numpy()  # every block alike
    hit = same.any(axis=1)
    masked[hit] = lifted(masked[hit], floor, blocks)
    return torch.from_numpy(masked)


# --- training ---------------------------------------------------------------------------------
def whitening_basis(w: np.ndarray, m: int) -> np.ndarray:
    """``(M, M)`` principal axes of trajectories' RBF weights ``(P, 2M)`` cells, each row scaled by its deviation.

    One basis for both coordinates, from their weights about their own means pooled: the map
    symmetries swap and mirror x and y, so a shared basis keeps them signed permutations of the
    whitened axes (:meth:`TargetUnits.turned_spread`). Signs fixed (each axis' largest entry positive),
    deviations floored at 1e-6 of the largest, so the basis is deterministic and invertible.
    """
    dev = np.concatenate([w[:, :m] - w[:, :m].mean(axis=0), w[:, m:] - w[:, m:].mean(axis=0)])
    var, vec = np.linalg.eigh(dev.T @ dev / max(len(dev) - 1, 1))
    var, vec = var[::-1], vec[:, ::-1]  # largest first
    vec = vec * np.sign(vec[np.abs(vec).argmax(axis=0), np.arange(m)])
    sd = np.sqrt(np.maximum(var, 1e-12 * max(var[0], 1e-12)))
    return sd[:, None] * vec.T


def _weights(envs: list[Environment], emb: RBFEmbedding) -> tuple[np.ndarray, np.ndarray]:
    """All trajectories' RBF weights ``(P, 2M)`` and the index of their environment ``(P,)``."""
    trajs = [t for e in envs for t in e.trajectories]
    owner = np.concatenate([np.full(len(e.trajectories), i) for i, e in enumerate(envs)])
    return emb.fit(trajs), owner


def _check_phi_model(phi_model: "OCTNet", config: OCTNetConfig, ids: list[str], floor: float | None = None,
                     w_mean: np.ndarray | None = None, w_std: np.ndarray | None = None,
                     basis: np.ndarray | None = None) -> None:
    """ModelFileError unless ``phi_model`` can take the windows this training's gate turns away (:func:`fit_octnet`).

    Without ``floor`` (before the features are computed) only what the config and the reference
    ids tell; with it, also the floor and the target units.
    """
    if not isinstance(phi_model, OCTNet) or phi_model.config.image_features or not phi_model.config.conditional:
        raise ModelFileError("the phi model must be a conditional OCTNet without image features, or a gated one "
                             "(its phi network)")
    c = phi_model.config
    if not same_layers(c.mdn, config.mdn):  # its dropout may differ: it acted in its own training only
        raise ModelFileError(f"the phi model's mixture differs: {c.mdn} against {config.mdn}")
    fields = ("n_basis", "basis_length_scale", "ridge", "hausdorff_length_scale", "feature_regions", "whiten")
    same = {k: getattr(c, k) == getattr(config, k) for k in fields}
    same["reference maps"] = phi_model.reference_ids == ids
    if floor is not None:
        same["feature floor"] = np.isclose(phi_model.feature_floor, floor)
        same["target units"] = (np.allclose(phi_model.w_mean, w_mean) and np.allclose(phi_model.w_std, w_std)
                                and (basis is None or np.allclose(phi_model.w_basis, basis)))
    if not all(same.values()):
        raise ModelFileError(f"the phi model was not trained on these maps as this model is: its "
                             f"{', '.join(k for k, v in same.items() if not v)} differ")


@torch.no_grad()
def _recalibrate_batchnorm(net: MDN, phi: torch.Tensor) -> None:
    """Recompute BatchNorm statistics exactly over the training maps.

    Set every BatchNorm's running statistics to the exact mean/variance over ``phi`` (the
    distinct training maps): inference then sees the statistics it was trained under.
    """
    bns = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    saved = [bn.momentum for bn in bns]
    for bn in bns:
        bn.reset_running_stats()
        bn.momentum = None  # cumulative average: one full batch gives the exact statistics
    net.train()
    net.hidden(phi)
    for bn, m in zip(bns, saved):
        bn.momentum = m


def fit_octnet(train_envs: list[Environment], val_envs: list[Environment] | None = None,
               config: OCTNetConfig = OCTNetConfig(), progress: bool = True, log: Log = print,
               checkpoint: str | Path | None = None, phi_model: "OCTNet | None" = None) -> OCTNet:
    """Train OCTNet.

    Train OCTNet on ``train_envs`` (maps of one shape with trajectories in cells); validation
    NLL on ``val_envs`` after every epoch; with ``checkpoint``, the model so far is written there
    after every epoch.

    ``phi_model``, with ``image_features``: a model without them, trained on the same maps (the
    same references, feature floor and target units: checked), whose network takes the windows
    the image gate turns away (image flag 0, :class:`~octnet_core.mdn.GatedMDN`); the network
    trained here takes the others; a gated model serves with its phi network (:meth:`OCTNet.phi_part`).
    Without it, ``image_dropout`` must be > 0 (one network reads both).
    """
    if config.image_features and phi_model is None and not config.image_dropout > 0:
        raise ValueError("image_features needs a model for the windows the image gate turns away (phi_model) or "
                         "image_dropout > 0")
    if phi_model is not None and not config.image_features:
        raise ValueError("a phi_model is for image_features only")
    if isinstance(phi_model, OCTNet) and isinstance(phi_model.network, GatedMDN):
        phi_model = phi_model.phi_part()  # a gated model's phi network: train its image network again
    if not train_envs:
        raise DatasetError("no training environments")
    shapes = {e.map.shape for e in train_envs + (val_envs or [])}
    if len(shapes) != 1:
        raise DatasetError(f"all maps must have one shape, got {sorted(shapes)}")
    if any(not e.trajectories for e in train_envs):
        raise DatasetError("every training map needs trajectories")
    t0 = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    envs = augment(train_envs) if config.augment else list(train_envs)
    emb = RBFEmbedding(config.n_basis, config.basis_length_scale, config.ridge)
    ref_occ = np.stack([e.map.occupied() for e in envs])  # the references: the training maps as given
    # each training map's versions (rows of ``every``): itself, and for scene windows with
    # scene_symmetries (every map with map_symmetries), its 7 other symmetries (seen by training,
    # not references)
    every, versions = list(envs), [[i] for i in range(len(envs))]
    if (config.scene_symmetries or config.map_symmetries) and not config.augment:
        for i, e in enumerate(envs):
            if config.map_symmetries or scene_of(e.id):
                versions[i] += list(range(len(every), len(every) + 7))
                every += augment([e])[1:]
    if phi_model is not None:  # what can be checked before the features are computed (minutes on a full set)
        _check_phi_model(phi_model, config, [e.id for e in envs])
    encoder = HausdorffEncoder(ref_occ, config.hausdorff_length_scale, config.feature_regions)
    blocks = encoder.blocks
    pixels = 1 + ref_occ[0].size if config.image_features else 0  # the image flag and the window's cells follow phi

    def features(occ: np.ndarray) -> torch.Tensor:  # (K, N * blocks [+ 1 + H * W]); a constant for the
        if not config.conditional:  # unconditional baseline. The image flag is 1 for every map trained or
            return torch.zeros((len(occ), len(ref_occ) * blocks))  # scored here: the gate acts on new windows
        raw = with_cells(encoder.encode(occ), occ, config.image_features, 0.0, len(ref_occ))
        return torch.from_numpy(lifted(raw, floor, blocks, pixels))

    floor, gate = 0.0, 0.0
    phi = features(ref_occ)  # a training map's own entry is 1: the floor does not act on it
    source = np.array([e.id.split("#")[0] for e in envs])
    if config.conditional:
        nearest = nearest_other_similarity(phi[:, :len(ref_occ)].numpy(), source)  # (N,)
        if config.feature_floor_quantile > 0:
            floor = float(np.quantile(nearest, config.feature_floor_quantile))
        if config.image_features:  # from the maps as given, where there are any
            plain = np.array([not (is_zoomed(e.id) or scene_of(e.id)) for e in envs])
            gate = image_gate(nearest[plain] if plain.any() else nearest, config.image_gate_quantile,
                              config.image_gate_margin, config.hausdorff_length_scale)
    if len(every) > len(envs):  # the other symmetries (scene windows; every map with map_symmetries), lifted
        # like any new map; their image is read whatever the gate: they are training maps, turned
        phi = torch.cat([phi, features(np.stack([e.map.occupied() for e in every[len(envs):]]))])
    if config.exclude_self and config.conditional:
        # a training map is one of the references, so its own entry is S_H = 1; no new map has
        # that. Zero it (and its symmetric copies'), so training sees the features a new map gets.
        same = np.zeros(tuple(phi.shape), bool)
        same[:len(envs)] = np.tile(source[:, None] == source[None, :], (1, blocks))  # every block alike
        phi = phi.masked_fill(torch.from_numpy(same), 0.0)
    if config.exclude_own_scene and config.conditional:
        phi = _without_own_scene(phi, [e.id for e in every], [e.id for e in envs], floor, blocks)
    w, owner = _weights(every, emb)
    given = w[owner < len(envs)]  # the target units from the maps as given, not their turned versions: a
    w_mean, w_std = given.mean(axis=0), given.std(axis=0) + 1e-6  # phi model trained without them shares them
    basis = whitening_basis(given, config.n_basis) if config.whiten else None
    if phi_model is not None:
        _check_phi_model(phi_model, config, [e.id for e in envs], floor, w_mean, w_std, basis)
    units = TargetUnits(w_mean, w_std, basis).to_units
    z = torch.from_numpy(units(w).astype(np.float32))
    if val_envs:
        # the image flag 1 throughout: the held-out NLL is the network trained here, whatever the gate
        val_phi = features(np.stack([e.map.occupied() for e in val_envs]))
        vw, vowner = _weights(val_envs, emb)
        val_z, val_owner = torch.from_numpy(units(vw).astype(np.float32)), torch.from_numpy(vowner)
    log(f"{len(envs)} training maps ({len(train_envs)} before symmetries, {len(every)} with the versions "
        f"seen by training), {len(w)} trajectories, "
        f"phi {phi.shape[1]}-d, w {w.shape[1]}-d; features and embedding in {time.perf_counter() - t0:.1f} s")

    net = MDN(config.mdn, phi.shape[1], w.shape[1], ref_occ.shape[1:], config.image_features)
    unseen = None if phi_model is None else copy.deepcopy(phi_model.network)  # once, not per checkpoint
    without_image = phi
    if config.image_dropout > 0 and pixels:
        dropped = phi[np.arange(round(config.image_dropout / (1 - config.image_dropout) * len(phi))) % len(phi)]
        dropped[:, -pixels] = 0.0
        without_image = torch.cat([phi, dropped])
    opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    # the network kept: the trained one, or the moving average of its weights (BatchNorm statistics averaged
    # too, then recomputed each epoch with bn_recalibrate)
    ema = None if not config.ema_decay else torch.optim.swa_utils.AveragedModel(
        net, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(config.ema_decay), use_buffers=True)
    kept = net if ema is None else ema.module
    batches = MapBatches(owner, len(every))
    # scene windows and windows of maps drawn larger: a share of each per pass, drawn anew each pass
    shares = [(np.flatnonzero([bool(scene_of(e.id)) for e in envs]), config.scene_weight),
              (np.flatnonzero([is_zoomed(e.id) for e in envs]), config.zoom_weight)]
    shares = [(rows, int(round(weight * len(rows)))) for rows, weight in shares]
    per_epoch = -(-(len(envs) - sum(len(rows) - n for rows, n in shares)) // config.maps_per_batch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs * per_epoch)
    perm = np.zeros(0, np.intp)

    def step(i: int) -> dict[str, float] | None:
        nonlocal perm
        s = i % per_epoch
        if s == 0:  # a new epoch: the maps in a new order
            net.train()
            keep = np.arange(len(envs))
            for rows, n in shares:
                if n != len(rows):  # a different share of these windows each pass (none: n = 0 = len)
                    whole, rest = divmod(n, len(rows))  # above 1: every one `whole` times, and a share again
                    keep = np.concatenate([keep[~np.isin(keep, rows)], np.tile(rows, whole),
                                           rng.choice(rows, rest, replace=False)])
            perm = rng.permutation(keep)
        maps = perm[s * config.maps_per_batch:(s + 1) * config.maps_per_batch]
        if len(maps) < 2:  # BatchNorm needs two rows
            return None
        maps = np.array([versions[k][rng.integers(len(versions[k]))] for k in maps])  # 32 maps: not a hot loop
        rows, local = batches.rows(rng, maps, config.trajectories_per_map)
        x, y = phi[torch.from_numpy(maps)], z[torch.from_numpy(rows)]  # (B, N), (R, 2M)
        if config.feature_noise > 0:  # drawn only when on: training without it is unchanged
            noise = config.feature_noise * torch.randn_like(x)
            if pixels:  # on S_H only, not on the cells
                noise[:, -pixels:] = 0.0
            x = x + noise
        if config.image_dropout > 0 and pixels:  # these maps go on phi alone this step
            x = x.clone()
            x[torch.from_numpy(rng.random(len(x)) < config.image_dropout), -pixels] = 0.0
        if config.target_noise > 0:
            y = y + config.target_noise * torch.randn_like(y)
        loss = net.nll(x, y, torch.from_numpy(local))
        out = {"train_nll": gradient_step(loss, opt, net.parameters(), sched)}
        if ema is not None:
            ema.update_parameters(net)
        return out

    def evaluate() -> dict[str, float]:  # end of an epoch
        if config.bn_recalibrate:  # over every version of every training map (and as many without the image
            _recalibrate_batchnorm(kept, without_image)  # as image_dropout trains on)
        net.eval()
        kept.eval()
        if not val_envs:
            return {}
        with torch.no_grad():
            return {"val_nll": float(kept.nll(val_phi, val_z, val_owner))}

    def model(history: list[dict]) -> OCTNet:
        info = {"train_ids": [e.id for e in train_envs], "val_ids": [e.id for e in val_envs or []],
                "history": [{"epoch": k + 1, **r} for k, r in enumerate(history)],
                "train_seconds": time.perf_counter() - t0, "torch": torch.__version__}
        if phi_model is not None:
            info["phi_model"] = phi_model.info.get("command") or "a model without image features"
        out = kept if unseen is None else GatedMDN(kept, unseen)
        return OCTNet(config, ref_occ, [e.id for e in envs], w_mean, w_std, out, info, floor, basis, gate)

    save = (lambda history: model(history).save(checkpoint)) if checkpoint else None
    history, periods = train_loop(step, config.epochs * per_epoch, per_epoch, name="OCTNet", evaluate=evaluate,
                                  checkpoint=save, progress=progress, log=log,
                                  hint=f". Try a lower --lr (now {config.lr}) or a larger --scale-floor")
    out = model(history)
    out.info["seconds_per_epoch"] = float(np.mean(periods)) if periods else 0.0
    return out

