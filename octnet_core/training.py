"""Training OCTNet: features of the training maps, RBF weights of their trajectories, and the MDN
fitted by NLL with Adam; validation NLL per epoch; stops with a clear error if the loss diverges."""
from __future__ import annotations

import math
import time
import numpy as np
import torch
from tqdm import tqdm

from .datasets import Environment, augment
from .embedding import RBFEmbedding
from .errors import DatasetError, TrainingDivergedError
from .features import HausdorffEncoder
from .mdn import MDN, MDNConfig
from .model import OCTNet, OCTNetConfig


def _weights(envs: list[Environment], emb: RBFEmbedding) -> tuple[np.ndarray, np.ndarray]:
    """All trajectories' RBF weights ``(P, 2M)`` and the index of their environment ``(P,)``."""
    trajs = [t for e in envs for t in e.trajectories]
    owner = np.concatenate([np.full(len(e.trajectories), i) for i, e in enumerate(envs)])
    return emb.fit(trajs), owner


@torch.no_grad()
def _recalibrate_batchnorm(net: MDN, phi: torch.Tensor) -> None:
    """Set every BatchNorm's running statistics to the exact mean/variance over ``phi`` (the
    distinct training maps): inference then sees the statistics it was trained under."""
    bns = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    saved = [bn.momentum for bn in bns]
    for bn in bns:
        bn.reset_running_stats()
        bn.momentum = None  # cumulative average: one full batch gives the exact statistics
    net.train()
    net.body(phi)
    for bn, m in zip(bns, saved):
        bn.momentum = m


def fit(train_envs: list[Environment], val_envs: list[Environment] | None = None,
        config: OCTNetConfig = OCTNetConfig(), progress: bool = True, log=print) -> OCTNet:
    """Train a model on ``train_envs`` (maps of one shape with trajectories in cells)."""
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
    ref_occ = np.stack([e.map.occupied() for e in envs])
    encoder = HausdorffEncoder(ref_occ, config.hausdorff_length_scale)
    constant = not config.conditional  # the unconditional baseline: phi carries no map information
    phi = torch.from_numpy(np.zeros((len(ref_occ), len(ref_occ)), np.float32) if constant else encoder.encode(ref_occ))
    w, owner = _weights(envs, emb)
    w_mean, w_std = w.mean(axis=0), w.std(axis=0) + 1e-6
    z = torch.from_numpy(((w - w_mean) / w_std).astype(np.float32))
    if val_envs:
        val_occ = np.stack([e.map.occupied() for e in val_envs])
        val_phi = torch.from_numpy(np.zeros((len(val_occ), len(ref_occ)), np.float32) if constant
                                   else encoder.encode(val_occ))
        vw, vowner = _weights(val_envs, emb)
        val_z = torch.from_numpy(((vw - w_mean) / w_std).astype(np.float32))
        val_owner = torch.from_numpy(vowner)
    setup_s = time.perf_counter() - t0
    log(f"{len(envs)} training maps ({len(train_envs)} before symmetries), {len(w)} trajectories, "
        f"phi {phi.shape[1]}-d, w {w.shape[1]}-d; features and embedding in {setup_s:.1f} s")

    mdn_config = MDNConfig(in_dim=phi.shape[1], out_dim=w.shape[1], n_components=config.n_components,
                           width=config.width, depth=config.depth, dropout=config.dropout,
                           distribution=config.distribution, scale_floor=config.scale_floor,
                           bn_eps=config.bn_eps, bn_momentum=config.bn_momentum)
    net = MDN(mdn_config)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    # Batches are groups of maps with all their trajectories: the network runs once per map.
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(len(envs) + 1))
    steps_per_epoch = math.ceil(len(envs) / config.maps_per_batch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs * steps_per_epoch)
    history = []
    epoch_times = []
    for epoch in range(config.epochs):
        te = time.perf_counter()
        net.train()
        perm = rng.permutation(len(envs))
        total, count = 0.0, 0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress,
                   leave=False, unit="batch")
        for s in bar:
            maps = perm[s * config.maps_per_batch:(s + 1) * config.maps_per_batch]
            if len(maps) < 2:  # BatchNorm needs two rows
                continue
            counts = starts[maps + 1] - starts[maps]
            if config.trajectories_per_map:  # a random subset (with replacement) of each map's paths
                k = config.trajectories_per_map
                pick = (rng.random((len(maps), k)) * counts[:, None]).astype(np.intp)
                rows = order[(starts[maps][:, None] + pick).ravel()]
                local = np.repeat(np.arange(len(maps)), k)
            else:
                rows = np.concatenate([order[starts[i]:starts[i + 1]] for i in maps])
                local = np.repeat(np.arange(len(maps)), counts)
            idx = torch.from_numpy(rows)
            loss = net.nll(phi[torch.from_numpy(maps)], z[idx], torch.from_numpy(local))
            if not torch.isfinite(loss):
                raise TrainingDivergedError(
                    f"training diverged at epoch {epoch + 1}, batch {s + 1}: loss is {loss.item()}; "
                    f"no model was written. Try a lower --lr (now {config.lr}) or a larger --scale-floor")
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
            count += len(idx)
            if s % 20 == 0:
                bar.set_postfix(nll=f"{total / count:.3f}")
        if config.bn_recalibrate:
            _recalibrate_batchnorm(net, phi)
        net.eval()
        rec = {"epoch": epoch + 1, "train_nll": total / max(count, 1)}
        if val_envs:
            with torch.no_grad():
                rec["val_nll"] = float(net.nll(val_phi, val_z, val_owner))
        if not all(math.isfinite(v) for v in rec.values()):
            raise TrainingDivergedError(f"training diverged at epoch {epoch + 1}: {rec}; no model was written")
        epoch_times.append(time.perf_counter() - te)
        history.append(rec)
        log(f"epoch {epoch + 1}/{config.epochs}: train NLL {rec['train_nll']:.3f}"
            + (f", validation NLL {rec['val_nll']:.3f}" if "val_nll" in rec else "")
            + f" ({epoch_times[-1]:.1f} s)")
    info = {
        "train_ids": [e.id for e in train_envs],
        "val_ids": [e.id for e in val_envs] if val_envs else [],
        "history": history,
        "train_seconds": time.perf_counter() - t0,
        "seconds_per_epoch": float(np.mean(epoch_times)) if epoch_times else 0.0,
        "torch": torch.__version__,
    }
    return OCTNet(config, ref_occ, [e.id for e in envs], w_mean, w_std, net, info)

