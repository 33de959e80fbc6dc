"""The OCTNet estimator: Hausdorff features -> MDN over RBF weights -> rejection sampling.

scikit-learn style: settings in :class:`OCTNetConfig`, ``fit`` (in :mod:`octnet_core.training`)
returns the fitted model, ``sample(map, n, ...)`` draws valid trajectories, ``save``/``load`` use
safetensors for arrays and a JSON file for metadata (never a pickle).
"""
from __future__ import annotations

import functools

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch
from safetensors.numpy import load_file, save_file

from .embedding import RBFEmbedding
from .errors import ModelFileError
from .features import HausdorffEncoder
from .maps import DEFAULT_OCCUPIED_THRESHOLD, OccupancyMap
from .mdn import MDN, MDNConfig
from .sampler import SampleResult, rejection_sample

FORMAT = "octnet-model"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class OCTNetConfig:
    """Everything that defines a model and its training recipe."""

    distribution: str = "normal"
    n_components: int = 60
    width: int = 500
    depth: int = 3
    dropout: float = 0.25
    n_basis: int = 20
    basis_length_scale: float | None = None  # None: spacing^2
    ridge: float = 1e-3
    hausdorff_length_scale: float = 50.0
    augment: bool = False  # train on the 8 symmetries of every training map (measured worse: RESULTS.md)
    epochs: int = 300  # passes over the training maps
    maps_per_batch: int = 32  # a batch is this many maps with their trajectories
    trajectories_per_map: int = 16  # per map and step, drawn at random with replacement; 0: all of them
    lr: float = 1e-3
    weight_decay: float = 0.0
    bn_eps: float = 1e-3
    bn_momentum: float = 0.01
    bn_recalibrate: bool = True  # recompute BatchNorm statistics over the training maps each epoch
    scale_floor: float = 1e-3
    temperature: float = 1.0  # default sampling temperature (multiplies component scales)
    mixture_temperature: float = 1.0  # default temperature of the mixture weights (divides logits)
    seed: int = 0
    conditional: bool = True  # False: phi is a constant (the unconditional baseline)

    @classmethod
    def from_dict(cls, d: dict) -> "OCTNetConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ModelFileError(f"model config has unknown keys: {', '.join(sorted(unknown))}")
        return cls(**d)


@dataclass
class OCTNet:
    """A fitted OCTNet. Construct through :func:`octnet_core.training.fit` or :meth:`load`."""

    config: OCTNetConfig
    reference_occupied: np.ndarray  # (N, H, W) bool, the maps phi is measured against
    reference_ids: list[str]
    w_mean: np.ndarray  # (2M,) cells
    w_std: np.ndarray  # (2M,) cells
    network: MDN
    info: dict = field(default_factory=dict)  # training record: ids, times, losses

    def __post_init__(self) -> None:
        self.embedding = RBFEmbedding(self.config.n_basis, self.config.basis_length_scale, self.config.ridge)
        self.encoder = HausdorffEncoder(self.reference_occupied, self.config.hausdorff_length_scale)
        self.network.eval()

    @functools.cached_property
    def reference_clearance(self) -> float:
        """Median distance (cells) from a free cell of the reference maps to the nearest occupied one."""
        from .windows import median_clearance

        return median_clearance(self.reference_occupied)

    @property
    def window_shape(self) -> tuple[int, int]:
        """(H, W) cells of the maps the model takes."""
        return self.encoder.shape

    def encode(self, maps: list[OccupancyMap]) -> np.ndarray:
        """Maps of the model's window shape -> phi ``(K, N)``."""
        self._check_shapes(maps)
        return self.features(np.stack([m.occupied() for m in maps]))

    def features(self, occupied: np.ndarray) -> np.ndarray:
        """Occupied grids ``(K, H, W)`` bool -> phi ``(K, N)`` float32: S_H against each reference
        map, or zeros for an unconditional model."""
        if not self.config.conditional:
            return np.zeros((len(occupied), len(self.reference_ids)), np.float32)
        return self.encoder.encode(occupied)

    def _check_shapes(self, maps: list[OccupancyMap]) -> None:
        for m in maps:
            if m.shape != self.window_shape:
                raise ValueError(f"map '{m.name}' is {m.shape[0]}x{m.shape[1]} cells; this model takes "
                                 f"{self.window_shape[0]}x{self.window_shape[1]}-cell maps")

    def drawer(self, phi: np.ndarray, seed: int | None, temperature: float | None = None,
               mixture_temperature: float | None = None):
        """A function ``k -> (weights (k, 2M) cells, components (k,))`` drawing from p(w | phi) for
        one map's ``phi`` ``(N,)``; the seed makes the sequence of draws reproducible."""
        gen = torch.Generator().manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**63))
        temp = self.config.temperature if temperature is None else float(temperature)
        mix = self.config.mixture_temperature if mixture_temperature is None else float(mixture_temperature)
        with torch.no_grad():
            params = self.network(torch.from_numpy(np.asarray(phi, dtype=np.float32)[None]))

        def draw(k: int) -> tuple[np.ndarray, np.ndarray]:
            z, comp = self.network.draw(params, k, generator=gen, temperature=temp, mixture_temperature=mix)
            return z[0].double().numpy() * self.w_std + self.w_mean, comp[0].numpy()

        return draw

    def sample(self, m: OccupancyMap, n: int, n_points: int = 50, seed: int | None = 0,
               max_attempts: int = 20000, temperature: float | None = None,
               mixture_temperature: float | None = None,
               occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD) -> SampleResult:
        """Up to ``n`` valid trajectories in ``m`` (``(K, n_points, 2)`` in the map frame, metres;
        for Occ-Traj120 maps metres are cells). ``m`` must have the model's window shape."""
        phi = self.encode([m])[0]
        res = rejection_sample(self.drawer(phi, seed, temperature, mixture_temperature), self.embedding, m, n, n_points,
                               max_attempts, occupied_threshold=occupied_threshold)
        return SampleResult(m.grid_to_world(res.trajectories), res.components, res.weights,
                            res.attempts, res.valid)

    def windows_drawer(self, occupied: np.ndarray, seed: int | None, temperature: float | None = None):
        """For K windows ``(K, H, W)`` bool (occupied or unknown), a function ``(active (A,) window
        indices, b) -> (A, b, 2M)`` weights in cells: b draws from each active window's p(w | phi).
        The network runs once here; every later round only draws from the mixtures."""
        with torch.no_grad():
            params = self.network(torch.from_numpy(self.features(occupied)))
        gen = torch.Generator().manual_seed(int(seed) if seed is not None else int(torch.seed() % 2**63))
        temp = self.config.temperature if temperature is None else float(temperature)

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            z, _ = self.network.draw(tuple(t[active] for t in params), b, generator=gen, temperature=temp)
            return z.double().numpy() * self.w_std + self.w_mean

        return draw

    def map_drawer(self, m: OccupancyMap, seed: int | None, temperature: float | None = None):
        """:meth:`drawer` for map ``m`` (the model's window shape)."""
        return self.drawer(self.encode([m])[0], seed, temperature)

    # --- persistence --------------------------------------------------------------------------
    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<stem>.safetensors`` (arrays) and ``<stem>.json`` (metadata)."""
        st, js = model_paths(path)
        st.parent.mkdir(parents=True, exist_ok=True)
        tensors = {f"net.{k}": v.detach().cpu().numpy() for k, v in self.network.state_dict().items()}
        tensors["reference_occupied"] = np.packbits(self.reference_occupied, axis=-1)
        tensors["w_mean"] = self.w_mean.astype(np.float64)
        tensors["w_std"] = self.w_std.astype(np.float64)
        save_file(tensors, str(st), metadata={"format": FORMAT, "version": str(FORMAT_VERSION)})
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "config": asdict(self.config),
            "mdn": self.network.config_dict(),
            "window_shape": list(self.window_shape),
            "reference_ids": self.reference_ids,
            "weights_file": st.name,
            "info": self.info,
        }
        js.write_text(json.dumps(meta, indent=1))
        return st, js

    @classmethod
    def load(cls, path: str | Path) -> "OCTNet":
        """Load a model saved by :meth:`save`; checks format, version and every array's shape."""
        st, js = model_paths(path)
        if not js.exists() or not st.exists():
            raise ModelFileError(f"model not found: need {js} and {st}")
        try:
            meta = json.loads(js.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ModelFileError(f"{js}: not a readable JSON model description ({e})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ModelFileError(f"{js}: not an octnet model file (format '{meta.get('format') if isinstance(meta, dict) else None}')")
        if meta.get("version") != FORMAT_VERSION:
            raise ModelFileError(f"{js}: model format version {meta.get('version')} is not supported "
                                 f"(this octnet reads version {FORMAT_VERSION}); retrain or upgrade")
        try:
            config = OCTNetConfig.from_dict(meta["config"])
            mdn_config = MDNConfig(**meta["mdn"])
            h, w = meta["window_shape"]
            ref_ids = list(meta["reference_ids"])
        except (KeyError, TypeError, ValueError) as e:
            raise ModelFileError(f"{js}: incomplete or invalid metadata ({e})") from None
        try:
            arrays = load_file(str(st))
        except Exception as e:  # safetensors raises its own error types for corrupt headers
            raise ModelFileError(f"{st}: not a readable safetensors file ({e})") from None
        for key in ("reference_occupied", "w_mean", "w_std"):
            if key not in arrays:
                raise ModelFileError(f"{st}: missing array '{key}'")
        ref = np.unpackbits(arrays["reference_occupied"], axis=-1)[..., :w].astype(bool)
        d = 2 * config.n_basis
        expect = {"reference_occupied": (len(ref_ids), h, w), "w_mean": (d,), "w_std": (d,)}
        got = {"reference_occupied": ref.shape, "w_mean": arrays["w_mean"].shape, "w_std": arrays["w_std"].shape}
        for k, shape in expect.items():
            if tuple(got[k]) != shape:
                raise ModelFileError(f"{st}: array '{k}' has shape {tuple(got[k])}, metadata says {shape}")
        if mdn_config.in_dim != len(ref_ids) or mdn_config.out_dim != d:
            raise ModelFileError(f"{js}: network dimensions ({mdn_config.in_dim} -> {mdn_config.out_dim}) do not "
                                 f"match {len(ref_ids)} reference maps and {d} weights")
        net = MDN(mdn_config)
        state = {k[4:]: torch.from_numpy(v.copy()) for k, v in arrays.items() if k.startswith("net.")}
        try:
            net.load_state_dict(state, strict=True)
        except RuntimeError as e:
            first = str(e).splitlines()[0] if str(e) else "mismatch"
            raise ModelFileError(f"{st}: network weights do not match the metadata ({first})") from None
        return cls(config, ref, ref_ids, arrays["w_mean"], arrays["w_std"], net, meta.get("info", {}))


def model_paths(path: str | Path) -> tuple[Path, Path]:
    """``model``, ``model.json`` or ``model.safetensors`` -> (safetensors path, JSON path)."""
    p = Path(path)
    if p.suffix in (".json", ".safetensors"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".safetensors"), p.with_name(p.name + ".json")
