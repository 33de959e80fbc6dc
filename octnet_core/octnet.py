"""OCTNet: Hausdorff features of a map -> mixture density network over RBF trajectory weights.

:class:`OCTNetConfig` holds the whole recipe (the network's part nested as
:class:`~octnet_core.mdn.MDNConfig`); :func:`~octnet_core.octnet_fit.fit_octnet` trains a model on maps with
trajectories; :class:`OCTNet` draws candidate weights for windows and saves as safetensors + JSON.
The unconditional baseline is the same model with phi held constant (``conditional=False``).
"""
from __future__ import annotations

import dataclasses
import functools
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from .embedding import RBFEmbedding
from .errors import ModelFileError
from .features import HausdorffEncoder, feature_blocks
from .interface import Draws, check_ensemble, check_windows, torch_generator
from .mdn import MDN, EnsembleMDN, GatedMDN, MDNConfig
from .persistence import ModelFile, module_arrays, write_model
from .sampler import curves_valid
from .streams import KeyedNoise
from .symmetry import chosen_windows, encode_versions, weights_back


MAX_IMAGE_FEATURES = 1024  # image_features at most
MAX_ZOOM_WEIGHT = 4.0  # zoom_weight at most: each zoomed window 4 times a pass
NEAREST_REFERENCES = 5  # reference maps whose mixtures make a window's second proposal (OCTNet.draws)
GROUPED_ROWS = 2048  # rows of windows x versions the network reads in one pass where versions are grouped
MAX_RESCUE_TEMPERATURE = 4.0  # rescue_temperature at most
# draws per window in each pilot round of the rescue (OCTNet.rescued_temperatures): RESCUE_MIN_DRAWS per
# component at equal weights, within these bounds (256 for one network of 60 components, as measured). A
# mixture of more components than the largest pilot can judge so (the node's symmetry average: 8 or 16
# versions of every component) is drawn without the rescue: there it rescued almost nothing and cost the
# node 1.7-2.4 times its time (docs/RESULTS.md, "components rescued from the walls")
RESCUE_PILOT = (256, 1024)
RESCUE_SEED_OFFSET = 7919  # the rescue's pilot draws from the seed + this
RESCUE_MIN_DRAWS = 4  # a component is judged on a pilot round only if it got at least this many of its draws
#: guards the reference features kept with a model (OCTNet.reference_features): two tilings sampled at
#: once (``parallel_tilings``), or a completion beside a prediction, may fill them at the same time
_CACHE_LOCK = threading.Lock()


@dataclass(frozen=True)
class OCTNetConfig:
    """Everything that defines an OCTNet model and its training recipe (defaults: the shipped one)."""

    mdn: MDNConfig = field(default_factory=MDNConfig)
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
    # the network kept is an exponential moving average of the weights over the steps (Polyak averaging), with
    # this decay per step (0.999: about the last 1,000 steps); 0: the last step's weights
    ema_decay: float = 0.0
    bn_recalibrate: bool = True  # recompute BatchNorm statistics over the training maps each epoch
    temperature: float = 1.0  # default sampling temperature (multiplies component scales)
    mixture_temperature: float = 1.0  # default temperature of the mixture weights (divides logits)
    # draws choose their mixture components by randomised quasi-Monte Carlo (mdn.stratified_components: every
    # prefix of a window's draws spread over the components as their weights say); False: independently
    stratified_components: bool = False
    # a component all of whose pilot draws in a window are rejected is drawn there at twice the temperature,
    # again while that fails, up to this temperature (OCTNet.rescued_temperatures); 0: off, every component
    # at ``temperature``
    rescue_temperature: float = 0.0
    seed: int = 0
    conditional: bool = True  # False: phi is a constant (the unconditional baseline)
    exclude_self: bool = False  # train on each map's similarities to the *other* references (measured worse)
    scene_symmetries: bool = False  # each step sees a scene window (id '<scene>@..') in one of its 8 symmetries
    map_symmetries: bool = False  # ... and every training map likewise (its versions seen by training, not references)
    # train each scene window on its similarities to references of *other* scenes and Occ-Traj120 only,
    # floor-lifted: the features a window of a building never seen gets
    exclude_own_scene: bool = False
    # per pass, this share of the scene windows (id '<scene>@..') is trained on (< 1 measured worse: RESULTS.md)
    scene_weight: float = 1.0
    # per pass, this share of the windows of maps drawn larger (id '<id>#x<f>:..', --zoom) is trained on; every
    # one stays a reference (1: all, as often as an Occ-Traj120 map; above 1, each several times a pass)
    zoom_weight: float = 1.0
    feature_floor_quantile: float = 0.0  # lift phi of maps unlike every reference (see OCTNet.features); 0: off
    symmetry_search: bool = False  # draw each window in the symmetry most like a reference (octnet_core.symmetry)
    # draw each window from all 8 of its symmetries' mixtures at once (test-time symmetry averaging), each
    # version weighted by its largest S_H to this power; 0: off (symmetry_search decides)
    symmetry_average: float = 0.0
    # the network's target units: False, each RBF weight standardised (the paper's independent weights);
    # True, the weights' principal axes (one basis shared by x and y), whitened, so that independent
    # components vary a curve along the directions trajectories vary together (see OCTNet.w_basis)
    whiten: bool = False
    # phi also holds S_H per block of a feature_regions x feature_regions partition of the window
    # (features.regional_hausdorff): where in the window it is like each reference; 1: the paper's phi
    feature_regions: int = 1
    # noise regularisation of the conditional density (Rothfuss et al. 2019, "Noise regularization for
    # conditional density estimation"): every training step adds Gaussian noise of this std to phi (S_H
    # units) and to the targets (the network's target units); 0: off, the default
    feature_noise: float = 0.0
    target_noise: float = 0.0
    # the network also sees the window's cells through a learned convolutional encoder of this many
    # outputs, beside phi (the baselines' map encoder); 0: phi alone, the paper's. The image is used only for
    # windows as like a reference as the training maps are to one another (largest S_H at least
    # OCTNet.image_gate); the others (a real building's windows) go on phi alone (fit_octnet's phi_model)
    image_features: int = 0
    # image_gate is this quantile of the training maps' (as given: not zoomed, not scene windows) similarity to
    # their nearest other reference, moved ``image_gate_margin`` cells further in the mean Hausdorff distance
    # delta_H (:func:`image_gate`). At margin 0, 5 and 8 of two sets of 64 held-out Occ-Traj120 maps fell below
    # the gate and lost most of what the image gives (docs/RESULTS.md, "the image gate one cell further")
    image_gate_quantile: float = 0.05
    image_gate_margin: float = 1.0
    # per training step, this share of the maps is trained without their image (phi alone), so that the network
    # learns both readings (measured worse than a second network for those windows, fit_octnet's ``phi_model``);
    # 0: always with it
    image_dropout: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.image_features, int) and 0 <= self.image_features <= MAX_IMAGE_FEATURES):
            raise ValueError(f"image_features must be a whole number from 0 to {MAX_IMAGE_FEATURES}, "
                             f"got {self.image_features!r}")
        if self.image_features and not self.conditional:
            raise ValueError("image_features needs a conditional model (the unconditional baseline sees no map)")
        if self.image_features and (self.exclude_self or self.exclude_own_scene):
            raise ValueError("image_features cannot be combined with exclude_self or exclude_own_scene")
        if not 0.0 <= self.image_gate_quantile <= 1.0:
            raise ValueError(f"image_gate_quantile must be in [0, 1], got {self.image_gate_quantile}")
        if not 0.0 <= self.image_gate_margin <= 40.0:
            raise ValueError(f"image_gate_margin must be in [0, 40] cells, got {self.image_gate_margin}")
        if not 0.0 <= self.image_dropout <= 0.9:
            raise ValueError(f"image_dropout must be in [0, 0.9], got {self.image_dropout}")
        if not (isinstance(self.feature_regions, int) and 1 <= self.feature_regions <= 10):
            raise ValueError(f"feature_regions must be a whole number from 1 to 10, got {self.feature_regions!r}")
        for name in ("epochs", "maps_per_batch"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        check_symmetry_average(self.symmetry_average, self.mdn.rank)
        if not 0.0 < self.scene_weight <= 1.0:
            raise ValueError(f"scene_weight must be in (0, 1], got {self.scene_weight}")
        if not 0.0 < self.zoom_weight <= MAX_ZOOM_WEIGHT:
            raise ValueError(f"zoom_weight must be in (0, {MAX_ZOOM_WEIGHT:g}], got {self.zoom_weight}")
        if not 0.0 <= self.feature_floor_quantile <= 1.0:
            raise ValueError(f"feature_floor_quantile must be in [0, 1], got {self.feature_floor_quantile}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.trajectories_per_map < 0 or self.weight_decay < 0:
            raise ValueError("trajectories_per_map and weight_decay must be >= 0")
        for name in ("feature_noise", "target_noise"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("lr", "hausdorff_length_scale", "temperature", "mixture_temperature"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not (self.rescue_temperature == 0 or 0 < self.rescue_temperature <= MAX_RESCUE_TEMPERATURE):
            raise ValueError(f"rescue_temperature must be 0 (off) or in (0, {MAX_RESCUE_TEMPERATURE:g}], "
                             f"got {self.rescue_temperature}")


@dataclass(frozen=True)
class TargetUnits:
    """The network's target units: RBF weights ``(..., 2M)`` cells <-> network units ``(..., 2M)``.

    ``basis`` None: each weight standardised, ``w = mean + z * std``. Otherwise the whitened
    principal axes ``(M, M)`` (:func:`whitening_basis`), one block per coordinate:
    ``w_x = mean_x + z_x @ basis``, the same for y.
    """

    mean: np.ndarray  # (2M,) cells
    std: np.ndarray  # (2M,) cells
    basis: np.ndarray | None = None  # (M, M) cells

    def __post_init__(self) -> None:
        if self.basis is None:
            return
        m = len(self.mean) // 2
        basis = np.asarray(self.basis, np.float64)
        if basis.shape != (m, m) or not np.isfinite(basis).all():
            raise ValueError(f"w_basis must be a finite ({m}, {m}) matrix, got shape {basis.shape}")
        zero = np.zeros((m, m))
        decode = np.block([[basis, zero], [zero, basis]])  # (2M, 2M): w = mean + z @ decode
        object.__setattr__(self, "decode", decode)
        object.__setattr__(self, "encode", np.linalg.inv(decode))

    def to_cells(self, z: np.ndarray) -> np.ndarray:
        """Network units ``(..., 2M)`` -> RBF weights ``(..., 2M)`` cells."""
        if self.basis is None:
            return z * self.std + self.mean
        return z @ self.decode + self.mean

    def to_units(self, w: np.ndarray) -> np.ndarray:
        """RBF weights ``(..., 2M)`` cells -> network units ``(..., 2M)`` (the inverse of :meth:`to_cells`)."""
        if self.basis is None:
            return (w - self.mean) / self.std
        return (w - self.mean) @ self.encode

    def spread_in_cells(self, sd: np.ndarray) -> np.ndarray:
        """Independent standard deviations in network units ``(..., 2M)`` -> each weight's own, cells.

        In the whitened units the weights in cells are correlated; these are their marginal deviations.
        """
        if self.basis is None:
            return sd * self.std
        return np.sqrt((sd * sd) @ (self.decode * self.decode))

    def turned_spread(self, sd: np.ndarray, turn: np.ndarray, size: int, embedding: RBFEmbedding) -> np.ndarray:
        """Turn standard deviations ``(A, b, 2M)`` in network units, drawn in symmetries ``turn`` ``(A,)``, back.

        A symmetry permutes and mirrors the coordinates. In cells that keeps independent weights
        independent; the whitened basis is shared by x and y, so its axes are permuted and
        mirrored alike (the map ``a`` below is a signed permutation; tested).
        """
        if self.basis is None:
            return np.abs(weights_back(sd * self.std, turn, size, embedding, shift=False)) / self.std
        rows = np.broadcast_to(self.decode, (len(turn), *self.decode.shape))
        a = weights_back(rows, turn, size, embedding, shift=False) @ self.encode  # (A, 2M, 2M): z' = z @ a
        return np.sqrt((sd * sd) @ (a * a))

    def turned_means(self, z: np.ndarray, turn: int, size: int, embedding: RBFEmbedding) -> np.ndarray:
        """Turn means ``(..., 2M)`` in network units, drawn in symmetry ``turn``, back: network units ``(..., 2M)``.

        ``to_units(weights_back(to_cells(z)))`` as the one affine map those three compose to (each is
        affine in the weights), applied in one product: the same means to float64 rounding.
        """
        m2 = len(self.mean)
        choice = np.array([int(turn)])
        lin = weights_back(np.eye(m2)[None], choice, size, embedding, shift=False)[0]  # (2M, 2M): w' = w @ lin + t
        shift = weights_back(np.zeros((1, 1, m2)), choice, size, embedding)[0, 0]  # (2M,)
        if self.basis is None:
            gain = (self.std[:, None] * lin) / self.std[None, :]
            offset = (self.mean @ lin + shift - self.mean) / self.std
        else:
            gain = self.decode @ lin @ self.encode
            offset = (self.mean @ lin + shift - self.mean) @ self.encode
        return z @ gain + offset

    def coordinate_bases(self) -> np.ndarray:
        """``(2, M, M)``: coordinate d's weights are ``mean_d + z_d @ bases[d]`` (diagonal for standardised units)."""
        if self.basis is None:
            m = len(self.mean) // 2
            return np.stack([np.diag(self.std[:m]), np.diag(self.std[m:])])
        return np.stack([self.basis, self.basis])


@dataclass
class OCTNet:
    """A fitted OCTNet. Construct through :func:`~octnet_core.octnet_fit.fit_octnet` or :meth:`from_file`."""

    config: OCTNetConfig
    reference_occupied: np.ndarray  # (N, H, W) bool, the maps phi is measured against
    reference_ids: list[str]
    w_mean: np.ndarray  # (2M,) cells
    w_std: np.ndarray  # (2M,) cells
    # gated with image_features and a second network for windows unlike every reference; an EnsembleMDN (the
    # gated one's image network, or the whole network) for networks trained apart on these references
    network: MDN | GatedMDN | EnsembleMDN
    info: dict = field(default_factory=dict)  # training record: ids, times, losses
    feature_floor: float = 0.0  # the largest entry of phi is lifted to at least this (0: never)
    # (M, M) with ``whiten``: a coordinate's weights are ``w_x = w_mean_x + z_x @ w_basis`` (y alike), rows
    # the principal axes scaled by their standard deviations; None: ``w = w_mean + z * w_std``
    w_basis: np.ndarray | None = None
    # with image_features: windows whose largest S_H is at least this are drawn with their image, the others
    # (by GatedMDN's second network, if any) on phi alone
    image_gate: float = 0.0

    def __post_init__(self) -> None:
        self.embedding = RBFEmbedding(self.config.n_basis, self.config.basis_length_scale, self.config.ridge)
        if (self.w_basis is None) == self.config.whiten:
            raise ValueError("w_basis must be given exactly when config.whiten is set")
        self.units = TargetUnits(self.w_mean, self.w_std, self.w_basis)
        self.encoder = HausdorffEncoder(self.reference_occupied, self.config.hausdorff_length_scale,
                                        self.config.feature_regions)
        self.network.eval()

    @property
    def method(self) -> str:
        """``octnet-normal``, ``octnet-laplace`` or ``unconditional``."""
        return f"octnet-{self.config.mdn.distribution}" if self.config.conditional else "unconditional"

    @property
    def window_shape(self) -> tuple[int, int]:
        return self.encoder.shape

    @functools.cached_property
    def reference_clearance(self) -> float:
        from .windows import median_clearance

        return median_clearance(self.reference_occupied)

    def features(self, occupied: np.ndarray) -> np.ndarray:
        """Compute the features phi of grids.

        Grids ``(K, H, W)`` bool -> phi ``(K, in_dim)`` float32: S_H against each reference map
        (``(K, N)``; with ``feature_regions`` the regions' S_H follow, :class:`HausdorffEncoder`), or
        zeros for an unconditional model. A row whose largest entry is below ``feature_floor``
        is scaled up so that it is ``feature_floor``: a training map is one of the references
        (its own S_H is 1), and the floor is a low quantile of how similar each training map is
        to its nearest *other* reference, so maps like the training maps keep their phi; a map
        unlike every reference (a real building's window: largest S_H 0.03-0.3) would otherwise
        give the network inputs far outside what it was trained on, and its curves leave the
        window. Lifted, the pattern of its nearest references is what counts.
        """
        occupied = check_windows(occupied, self.window_shape)
        if not self.config.conditional:
            return np.zeros((len(occupied), self.in_dim), np.float32)
        return self._lifted(self._encode(occupied))

    def _encode(self, occupied: np.ndarray, dt: np.ndarray | None = None) -> np.ndarray:
        """Unlifted inputs ``(K, in_dim)`` of grids ``(K, H, W)`` bool (``dt``: their distance transforms, if known).

        S_H, then with ``image_features`` the image flag and the cells (:func:`with_cells`).
        """
        return with_cells(self.encoder.encode(occupied, dt), occupied, self.config.image_features, self.image_gate,
                          self.n_references)

    @property
    def _pixels(self) -> int:
        """How many inputs follow S_H: the image flag and the H * W cells, or none."""
        return 1 + int(np.prod(self.window_shape)) if self.config.image_features else 0

    def _lifted(self, phi: np.ndarray) -> np.ndarray:
        return lifted(phi, self.feature_floor, self.encoder.blocks, self._pixels)

    @property
    def n_references(self) -> int:
        return len(self.reference_ids)

    @property
    def n_components(self) -> int:
        """Components of the network's mixtures: ``mdn.n_components`` times its ensemble's members (if any)."""
        return self.config.mdn.n_components * getattr(self.network, "copies", 1)

    @property
    def in_dim(self) -> int:
        """The network's input size.

        One S_H per reference (and per region with ``feature_regions``), then with
        ``image_features`` the image flag and the window's H * W cells.
        """
        return len(self.reference_ids) * self.encoder.blocks + self._pixels

    @property
    def averages_symmetries(self) -> bool:
        """Whether :meth:`draws` can average over a window's 8 symmetries (independent components only)."""
        return self.config.conditional and not self.config.mdn.rank

    def draws(self, blocked: np.ndarray, seed: int | None, temperature: float | None = None,
              symmetry_average: float | None = None, open_reading: np.ndarray | None = None,
              rescue_temperature: float | None = None, keys: np.ndarray | None = None) -> Draws:
        """Return draws from p(w | phi) of each window.

        Draws from p(w | phi) of each window; the network runs once here, every later round
        only samples the mixtures. Every window also gets an alternative proposal: the
        network's mixtures for the ``NEAREST_REFERENCES`` reference maps most similar to the
        window as it is (their own phi, inputs the network was trained on), weighted by S_H; the
        sampler switches to it where the first proposal fails
        (:func:`~octnet_core.sampler.settle_proposals`). With
        ``symmetry_search`` the first proposal is drawn in the window's version most like a
        reference and turned back; with ``symmetry_average`` > 0 (None: the model's own) it is
        drawn from all 8 versions' mixtures at once (:meth:`_averaged_params`).

        ``open_reading`` ``(K, H, W)`` bool, with the average only: the same windows with their
        unknown cells read as open space instead of walls (the view or the map ended there). The
        average then runs over both readings' 8 versions (16), each weighed by its own largest
        S_H; windows the two readings agree on are encoded once. The alternative proposal reads
        the windows as ``blocked``.

        ``rescue_temperature`` (None: the model's own; 0: off): components whose draws in a window
        are all invalid at the temperature are drawn there hotter (:meth:`rescued_temperatures`),
        in the first proposal only, where the mixture is small enough for a pilot to judge
        (:func:`rescuable`: not a symmetry average's).

        ``keys`` ``(K,)`` uint64 (:func:`~octnet_core.streams.window_keys`): each window draws from
        its own stream (:class:`~octnet_core.streams.KeyedNoise`) instead of ``seed``'s one for all,
        so its draws do not depend on the other windows (what else is in the batch moves the
        network's output only by float rounding).
        """
        power = self.config.symmetry_average if symmetry_average is None else float(symmetry_average)
        check_symmetry_average(power, self.config.mdn.rank)
        average = power > 0 and self.config.conditional
        versions = self._raw_versions(blocked, True if average else None)  # (V, K, in_dim): V = 8 searched, else 1
        n_win, n_ref = versions.shape[1], self.n_references
        if average:
            same = None
            if open_reading is not None:
                read, walls = check_windows(open_reading, self.window_shape), check_windows(blocked, self.window_shape)
                if read.shape != walls.shape:
                    raise ValueError(f"open_reading has {len(read)} windows, blocked {len(walls)}")
                same = ~(read != walls).any(axis=(1, 2))
                second = versions.copy()
                if not same.all():
                    second[:, ~same] = self._raw_versions(read[~same], True)
                versions = np.concatenate([versions, second])  # (16, K, N)
            params, choice = self._averaged_params(versions, power, same, grouped=keys is not None), None
            if keys is not None and same is not None and same.any():
                # a window whose readings agree draws from its first 8 versions alone (its second 8 are copies, the
                # same mixture): as it would on a map where no window reads unknown cells both ways
                logits = params[0].clone()
                logits[torch.from_numpy(same), logits.shape[1] // 2:] = -torch.inf
                params = (logits, *params[1:])
        else:
            raw, choice = _chosen(versions, n_ref)
            with torch.no_grad():
                params = self.network(torch.from_numpy(self._lifted(raw)))
        gen = torch_generator(seed)
        temp = self.config.temperature if temperature is None else float(temperature)
        mix = self.config.mixture_temperature
        size = self.window_shape[0]
        noise = None if keys is None else KeyedNoise(keys)
        if noise is not None and len(noise.keys) != n_win:
            raise ValueError(f"keys: {len(noise.keys)} for {n_win} windows")
        width = 2 * self.config.n_basis + self.config.mdn.rank  # the noise per draw

        def keyed(windows: np.ndarray, b: int, purpose: str, sub: int | None = None) -> tuple | None:
            if noise is None:
                return None
            u = noise.uniform(windows, b, 1, f"{purpose} components", sub)[..., 0]
            e = noise.uniform(windows, b, width, f"{purpose} normal", sub)
            return u.reshape(-1, b), e.reshape(-1, b, width)

        def sample(p: tuple, b: int, turn: np.ndarray | None = None, t: float | torch.Tensor = temp,
                   g: torch.Generator = gen, rows: np.ndarray | None = None, uniforms: tuple | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:  # (rows, b, 2M) cells, (rows, b) comps
            z, comp = self.network.draw(p, b, generator=g, temperature=t, mixture_temperature=mix,
                                        stratified=self.config.stratified_components,
                                        rows=None if rows is None else torch.from_numpy(np.asarray(rows, np.int64)),
                                        uniforms=uniforms)
            w = self.units.to_cells(z.double().numpy())
            return (w if turn is None else weights_back(w, turn, size, self.embedding)), comp.numpy()  # turned back

        def first(active: np.ndarray, b: int, t: float | torch.Tensor = temp, g: torch.Generator = gen,
                  purpose: str = "") -> tuple[np.ndarray, np.ndarray]:
            return sample(params, b, None if choice is None else choice[active], t, g, rows=active,
                          uniforms=keyed(active, b, purpose or "draw"))

        ceiling = self.config.rescue_temperature if rescue_temperature is None else float(rescue_temperature)
        per_component = None  # (K, Q) temperatures, where some component is rescued
        if ceiling > temp and rescuable(params[0].shape[1]):
            # the pilot on a stream of its own: the draws are those without it, but hotter where rescued
            pilot = torch_generator(None if seed is None else seed + RESCUE_SEED_OFFSET)
            per_component = torch.from_numpy(self.rescued_temperatures(
                functools.partial(first, g=pilot, purpose="pilot"), np.asarray(blocked, bool), temp, ceiling,
                params[0].shape[1]))

        def draw(active: np.ndarray, b: int) -> np.ndarray:
            if per_component is None:
                return first(active, b)[0]
            return first(active, b, per_component[torch.from_numpy(np.asarray(active))])[0]

        alternative = None
        if self.config.conditional:
            # the references most like the window as it is (not turned): a proposal that does not
            # rest on the network's reading of this window, nor on the search's choice, for
            # windows where the first one fails
            k = min(NEAREST_REFERENCES, n_ref)
            whole = versions[0][:, :n_ref]  # the whole windows' S_H
            top = np.argsort(-whole, axis=1, kind="stable")[:, :k]  # (K, k)
            share = np.take_along_axis(whole, top, axis=1).astype(np.float64) + 1e-12
            cdf = np.cumsum(share / share.sum(axis=1, keepdims=True), axis=1)  # (K, k)
            rng = np.random.default_rng(seed)
            mixtures = ReferenceMixtures(self)  # this call's own: its samples depend on nothing asked before

            def alternative(active: np.ndarray, b: int) -> np.ndarray:
                # only windows whose own proposal failed get here; each reference's mixture is computed once (a call)
                w = sample(mixtures(top[active].reshape(-1)), b, uniforms=keyed(active, b, "alternative", k))[0]
                w = w.reshape(len(active), k, b, -1)
                u = rng.random((len(active), b, 1)) if noise is None else \
                    noise.uniform(active, b, 1, "alternative source")
                src = np.minimum((u > cdf[active, None, :]).sum(axis=-1), k - 1)
                return np.take_along_axis(w, src[:, None, :, None], axis=1)[:, 0]  # (A, b, 2M)

        return Draws(draw, None, alternative, np.ones(n_win, bool) if alternative is not None else None)

    def rescued_temperatures(self, first: Callable[[np.ndarray, int, torch.Tensor], tuple[np.ndarray, np.ndarray]],
                             blocked: np.ndarray, temperature: float, ceiling: float,
                             n_components: int, pilot: int | None = None) -> np.ndarray:
        """``(K, Q)`` sampling temperature per window and mixture component: a component's draws rescued from walls.

        A low temperature sharpens every component towards its mean; where a mode's mean runs
        through a wall (a corridor that jogs), none of its draws is valid and the mode gets no
        sample at all, though at the model's own spread some are. So each window first draws
        ``pilot`` (None: ``RESCUE_MIN_DRAWS`` per component, within ``RESCUE_PILOT``) candidates
        from ``first(active, b, t) -> (w (A, b, 2M) cells, comp (A, b))`` at
        ``temperature`` and checks them against ``blocked`` ``(K, H, W)`` (as drawn, before the
        sampler's nudge). A component with at least ``RESCUE_MIN_DRAWS`` of them and none valid
        is drawn at twice the temperature, and piloted again while that fails, up to
        ``ceiling``. Components with a valid draw keep ``temperature``; the mixture weights are
        untouched. The pilot's draws are not kept.
        """
        if pilot is None:
            pilot = int(np.clip(RESCUE_MIN_DRAWS * n_components, *RESCUE_PILOT))
        k = len(blocked)
        temps = np.full((k, n_components), float(temperature), np.float32)
        raising = np.ones((k, n_components), bool)  # components still judged
        todo = np.arange(k)
        while len(todo):
            w, comp = first(todo, pilot, torch.from_numpy(temps[todo]))
            ok = curves_valid(self.embedding, w, blocked[todo])
            at = (np.arange(len(todo))[:, None] * n_components + comp).reshape(-1)  # (window, component), flat
            size = len(todo) * n_components
            drawn = np.bincount(at, minlength=size).reshape(len(todo), n_components)
            valid = np.bincount(at[ok.reshape(-1)], minlength=size).reshape(len(todo), n_components)
            fail = raising[todo] & (drawn >= RESCUE_MIN_DRAWS) & (valid == 0) & (temps[todo] < ceiling)
            temps[todo] = np.where(fail, np.minimum(2 * temps[todo], ceiling), temps[todo])
            raising[todo] = fail
            hot = fail & (temps[todo] < ceiling)  # raised, and may be raised again
            todo = todo[hot.any(axis=1)]
        return temps

    def _averaged_params(self, versions: np.ndarray, power: float, same: np.ndarray | None = None,
                         grouped: bool = False) -> tuple[torch.Tensor, ...]:
        """One mixture per window over all its versions' mixtures, turned back: ``(K, VQ, ...)``, V = 8 or 16.

        ``versions`` ``(8, K, N)`` unlifted S_H, or ``(16, K, N)`` for two readings of the windows
        (version s turned as s mod 8; ``same`` ``(K,)`` bool: windows whose second reading equals
        the first, whose network output is copied, not recomputed). Version s of a window weighs
        ``S_s ** power`` (S_s its largest S_H), normalised over the V; its components
        keep their own weights within it. Means and scales are turned back into the window's
        frame as RBF weights (a symmetry permutes and mirrors the coordinates, so independent
        components stay independent) and put back into the network's normalised units. The
        logits come scaled by the mixture temperature, so that the draw's division restores them.

        The network reads each version's windows as one batch; with ``grouped`` (windows drawing
        from keyed streams, where a rounding change moves one candidate, not every later one),
        as many versions as fit ``GROUPED_ROWS`` rows together: a map update's few windows then
        take one pass instead of 8 or 16. A row's output moves with its batch by float32 rounding only.
        """
        v, k, _ = versions.shape
        q, d = self.n_components, 2 * self.config.n_basis
        size, mix = self.window_shape[0], self.config.mixture_temperature
        best = versions[..., :self.n_references].max(axis=2).astype(np.float64) + 1e-12  # (8, K)
        log_alpha = power * np.log(best)
        log_alpha -= np.logaddexp.reduce(log_alpha, axis=0)  # (8, K)
        # filled one version at a time, so that only one version's network output exists at once
        logp = np.empty((k, v, q), np.float32)
        mu_z = np.empty((k, v, q, d), np.float32)
        sd_z = np.empty((k, v, q, d), np.float32)
        rows_of = [np.arange(k) if s < 8 or same is None else np.flatnonzero(~same) for s in range(v)]
        outputs: dict[int, tuple] = {}  # version -> its rows' network output, while it is being used
        group = max(1, GROUPED_ROWS // max(k, 1)) if grouped else 1  # versions per pass
        for s in range(v):  # the 8 (16) fixed versions; each one's rows are one batch (its rounding: the windows')
            turn = np.array([s % 8])
            rows = rows_of[s]
            if s >= 8 and same is not None:  # the first reading's components, where the readings agree
                mu_z[same, s], sd_z[same, s] = mu_z[same, s - 8], sd_z[same, s - 8]
                logp[same, s] = logp[same, s - 8] + mix * (log_alpha[s] - log_alpha[s - 8])[same, None]
            if not len(rows):
                continue
            n = len(rows)
            if s not in outputs:  # this version's pass, with the next versions' where grouped
                batch = [u for u in range(s, min(v, s + group)) if len(rows_of[u])]
                with torch.no_grad():
                    out = self.network(torch.from_numpy(self._lifted(np.concatenate(
                        [versions[u][rows_of[u]] for u in batch]))))[:3]
                ends = np.cumsum([len(rows_of[u]) for u in batch])
                outputs.update({u: tuple(o[e - len(rows_of[u]):e] for o in out) for u, e in zip(batch, ends)})
            logits, mu, scale = outputs.pop(s)
            logp[rows, s] = mix * (torch.log_softmax(logits.double() / mix, -1).numpy() + log_alpha[s][rows, None])
            mu_z[rows, s] = self.units.turned_means(mu.double().numpy().reshape(n * q, d), s % 8, size,
                                                    self.embedding).reshape(n, q, d)
            sd = self.units.turned_spread(scale.double().numpy().reshape(1, n * q, d), turn, size, self.embedding)
            sd_z[rows, s] = sd.reshape(n, q, d)
        return (torch.from_numpy(logp.reshape(k, v * q)), torch.from_numpy(mu_z.reshape(k, v * q, d)),
                torch.from_numpy(sd_z.reshape(k, v * q, d)))

    def reference_features(self, rows: np.ndarray) -> np.ndarray:
        """``(R, in_dim)`` float32 phi of the reference maps ``rows`` themselves (what the network was trained on).

        A reference's own entry is 1, so the floor (at most 1) never lifts these rows. Rows are
        computed when first asked for and kept (all N of them cost about a second).
        """
        rows = np.asarray(rows, dtype=np.intp)
        with _CACHE_LOCK:
            if "_reference_phi" not in self.__dict__:
                self._reference_phi = np.full((self.n_references, self.in_dim), np.nan, np.float32)
            todo = np.unique(rows[np.isnan(self._reference_phi[rows, 0])])
            if len(todo):
                self._reference_phi[todo] = self._encode(self.reference_occupied[todo])
            return self._reference_phi[rows]

    def _raw_versions(self, occupied: np.ndarray, search: bool | None = None) -> np.ndarray:
        """Unlifted phi ``(V, K, in_dim)`` of each window in its 8 symmetries with the search (V = 8), else as is (1).

        ``search`` None: the model's ``symmetry_search``.
        """
        occupied = check_windows(occupied, self.window_shape)
        if not self.config.conditional:
            return np.zeros((1, len(occupied), self.in_dim), np.float32)
        if not (self.config.symmetry_search if search is None else search):
            return self._encode(occupied)[None]
        return encode_versions(self._encode, occupied)

    def searched_features(self, occupied: np.ndarray, search: bool | None = None
                          ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return phi ``(K, in_dim)`` of each window's version most like a reference, and which ``(K,)``.

        With ``symmetry_search`` (or ``search``, where given) each window is encoded in all 8
        symmetries and the one whose largest S_H is highest is kept (the identity on ties); the
        choice is None without it (phi is :meth:`features`).
        """
        raw, choice = _chosen(self._raw_versions(occupied, search), self.n_references)
        return self._lifted(raw), choice

    def mixture(self, blocked: np.ndarray, temperature: float | None = None, search: bool | None = None,
                factored: bool = False) -> tuple:
        """Return p(w | phi) of each window as a mixture of diagonal Gaussians in window cells.

        Windows ``(K, H, W)`` bool -> (log mixture weights ``(K, Q)``, means ``(K, Q, 2M)`` cells,
        standard deviations ``(K, Q, 2M)`` cells), at the model's default temperatures unless
        ``temperature`` is given. Normal components are exact; a Laplace component of scale b is
        replaced by the Normal of the same mean and variance (sd = sqrt(2) b): the completions'
        closed-form conditioning (:mod:`octnet_core.completion`) needs Gaussians, and rejection
        against the map still decides what is valid. Low-rank components (``mdn.rank`` > 0), and a
        whitened model's without ``factored``, give their marginal standard deviations: the
        correlations are dropped there. ``search``
        overrides the model's ``symmetry_search`` (None: the model's own).

        ``factored``: keep a whitened model's correlations. The third item is then the
        components' independent deviations in network units ``(K, Q, 2M)`` and a fourth,
        :meth:`TargetUnits.coordinate_bases` ``(2, M, M)``, maps them to cells (coordinate d of a
        component is ``mean_d + (sd_d * eps) @ bases[d]``, eps standard normal; diagonal bases for
        a model in standardised units).
        """
        phi, choice = self.searched_features(blocked, search)
        with torch.no_grad():
            params = self.network(torch.from_numpy(phi))
        logits, mu = params[:2]
        temp = self.config.temperature if temperature is None else float(temperature)
        logp = torch.log_softmax(logits / self.config.mixture_temperature, -1).double().numpy()
        size, laplace = self.window_shape[0], self.config.mdn.distribution == "laplace"
        mean = self.units.to_cells(mu.double().numpy())
        if choice is not None:
            mean = weights_back(mean, choice, size, self.embedding)
        if factored:
            sd = self.network.marginal_scale(params).double().numpy() * temp * (np.sqrt(2.0) if laplace else 1.0)
            if choice is not None:
                sd = self.units.turned_spread(sd, choice, size, self.embedding)
            return logp, mean, sd, self.units.coordinate_bases()
        sd = self.units.spread_in_cells(self.network.marginal_scale(params).double().numpy() * temp)
        if laplace:
            sd = sd * np.sqrt(2.0)
        if choice is not None:  # a symmetry permutes and mirrors coordinates: sds stay diagonal
            sd = np.abs(weights_back(sd, choice, size, self.embedding, shift=False))
        return logp, mean, sd

    def phi_part(self) -> "OCTNet":
        """Return this gated model's phi network as a model of its own (the windows its gate turns away).

        An OCTNet without image features over the same references, feature floor and target units, whose
        network is this model's second one (shared, not copied); its ``info['command']`` is the command
        this model records for it (``info['phi_model']``). So a gated file can serve as ``phi_model`` when
        only the image network is trained again. ModelFileError for a model without a phi network.
        """
        if not isinstance(self.network, GatedMDN):
            raise ModelFileError("only a model with image features and a phi network (a gated one) has a phi part")
        return OCTNet(dataclasses.replace(self.config, image_features=0), self.reference_occupied,
                      self.reference_ids, self.w_mean, self.w_std, self.network.unseen,
                      {"command": self.info.get("phi_model")}, self.feature_floor, self.w_basis)

    @classmethod
    def ensemble(cls, models: list["OCTNet"], info: dict | None = None) -> "OCTNet":
        """Return one model whose mixture is the equal-weight mixture of ``models``' (a deep ensemble).

        The models must be single trainings (not ensembles) of one recipe on the same references
        (``octnet train --seed`` with one ``--zoom-seed``): the same config but for the seed and the sampling defaults
        (``SAMPLING_FIELDS``), references, feature floor, image gate and target units (ValueError
        naming what differs). Their networks become one
        :class:`~octnet_core.mdn.EnsembleMDN`; of gated models, their image networks do, and their
        phi networks too unless all are the same arrays (then that one network serves). The
        networks are shared, not copied. The config (its sampling defaults too) is the first model's.
        """
        def differences(first: "OCTNet", m: "OCTNet") -> dict[str, bool]:
            sampling = {name: getattr(first.config, name) for name in ("seed",) + SAMPLING_FIELDS}
            return {"config": dataclasses.replace(m.config, **sampling) == first.config,
                    "references": m.reference_ids == first.reference_ids
                    and np.array_equal(m.reference_occupied, first.reference_occupied),
                    "feature floor": m.feature_floor == first.feature_floor,
                    "image gate": m.image_gate == first.image_gate,
                    "target units": np.array_equal(m.w_mean, first.w_mean) and np.array_equal(m.w_std, first.w_std)
                    and (m.w_basis is None) == (first.w_basis is None)
                    and (m.w_basis is None or np.array_equal(m.w_basis, first.w_basis)),
                    # (no ensemble of ensembles)
                    "network kind": type(m.network) is type(first.network) and isinstance(m.network, (MDN, GatedMDN))
                    and not any(isinstance(getattr(x.network, "seen", None), EnsembleMDN) for x in (first, m))}

        check_ensemble(models, differences, " on its references")
        first = models[0]
        if isinstance(first.network, GatedMDN):
            unseen = [m.network.unseen for m in models]
            one = all(all(torch.equal(a, b) for a, b in zip(u.state_dict().values(), unseen[0].state_dict().values()))
                      for u in unseen[1:])
            net = GatedMDN(EnsembleMDN([m.network.seen for m in models]), unseen[0] if one else EnsembleMDN(unseen))
        else:
            net = EnsembleMDN([m.network for m in models])
        # what the members share (their training maps; the phi network's command), then what made each
        record = {k: first.info[k] for k in ("train_ids", "val_ids", "phi_model", "zoom") if k in first.info}
        record.update(ensemble_of=[m.info.get("command") for m in models], **(info or {}))
        return cls(first.config, first.reference_occupied, first.reference_ids, first.w_mean, first.w_std, net,
                   record, first.feature_floor, first.w_basis, first.image_gate)

    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``path.safetensors`` and ``path.json``."""
        arrays = {**module_arrays(self.network), "reference_occupied": np.packbits(self.reference_occupied, axis=-1),
                  "w_mean": self.w_mean.astype(np.float64), "w_std": self.w_std.astype(np.float64)}
        if self.w_basis is not None:
            arrays["w_basis"] = self.w_basis.astype(np.float64)
        extra = {"image_gate": self.image_gate} if self.config.image_features else {}
        return write_model(path, self.method, self.config, self.window_shape, arrays, self.info,
                           reference_ids=self.reference_ids, feature_floor=self.feature_floor, **extra)

    @classmethod
    def from_file(cls, f: ModelFile) -> "OCTNet":
        config = f.config(OCTNetConfig)
        if config.image_features and "image_gate_margin" not in f.meta["config"]:
            config = dataclasses.replace(config, image_gate_margin=0.0)  # saved before the margin: its gate had none
        ids = [str(i) for i in f.field("reference_ids", list)]
        h, w = f.window_shape
        d = 2 * config.n_basis
        packed = f.array("reference_occupied", (len(ids), h, (w + 7) // 8))
        ref = np.unpackbits(packed, axis=-1)[..., :w].astype(bool)
        pixels = 1 + h * w if config.image_features else 0  # the image flag and the cells
        n_phi = len(ids) * feature_blocks(config.feature_regions)

        def network(prefix: str, n_in: int, image: int) -> MDN | EnsembleMDN:  # one network, or an ensemble's
            one = lambda: MDN(config.mdn, n_in, d, (h, w), image)  # noqa: E731
            members = f.members(prefix)
            return EnsembleMDN([one() for _ in range(members)]) if members else one()

        net = network("net.members.", n_phi + pixels, config.image_features)
        if config.image_features and any(k.startswith("net.unseen.") for k in f.arrays):
            net = GatedMDN(network("net.seen.members.", n_phi + pixels, config.image_features),
                           network("net.unseen.members.", n_phi, 0))
        f.load_state(net)
        floor = float(f.field("feature_floor", (int, float))) if "feature_floor" in f.meta else 0.0
        if not 0.0 <= floor <= 1.0:
            raise ModelFileError(f"{f.json_path}: 'feature_floor' must be in [0, 1], got {floor}")
        basis = f.array("w_basis", (config.n_basis, config.n_basis)) if config.whiten else None
        # a file without a gate (image models from before it) reads every window's image, as it was trained
        gate = float(f.field("image_gate", (int, float))) if "image_gate" in f.meta else 0.0
        if not 0.0 <= gate <= 1.0:
            raise ModelFileError(f"{f.json_path}: 'image_gate' must be in [0, 1], got {gate}")
        try:
            model = cls(config, ref, ids, f.array("w_mean", (d,)), f.array("w_std", (d,)), net,
                        f.meta.get("info", {}), floor, basis, gate)
        except ValueError as e:
            raise ModelFileError(f"{f.weights_path}: {e}") from None
        if model.method != f.method:
            raise ModelFileError(f"{f.json_path}: method '{f.method}' but its config describes '{model.method}'")
        return model


#: config fields that say how a trained network is drawn from, not how it was trained
SAMPLING_FIELDS = ("temperature", "mixture_temperature", "stratified_components", "symmetry_search",
                   "symmetry_average", "rescue_temperature")


class ReferenceMixtures:
    """The network's mixtures for reference maps themselves, each computed when first asked for and kept.

    The second proposal of :meth:`OCTNet.draws` asks for the same references again and again while
    a tiling is sampled. One store serves one ``draws`` call, not the model: a row's mixture
    rounds as the float32 batch it was computed in does (up to about 4e-6 here), so a store kept
    across predictions, or shared by two tilings on two threads, would make the samples depend on
    what had been asked before, and when. Only the rows asked for are kept.
    """

    def __init__(self, model: OCTNet):
        self.model = model
        self._slot = np.full(model.n_references, -1, np.intp)  # row -> its place in the kept tensors
        self._kept: tuple[torch.Tensor, ...] = ()  # (rows computed, ...) each, in the order computed

    def __call__(self, rows: np.ndarray) -> tuple[torch.Tensor, ...]:
        """Return the mixture parameters of reference maps ``rows`` ``(R,)``: ``(R, ...)`` each, as the network's."""
        rows = np.asarray(rows, dtype=np.intp)
        todo = np.unique(rows[self._slot[rows] < 0])
        if len(todo):
            with torch.no_grad():  # the model keeps its network in eval mode
                new = self.model.network(torch.from_numpy(self.model.reference_features(todo)))
            self._slot[todo] = (len(self._kept[0]) if self._kept else 0) + np.arange(len(todo))
            self._kept = tuple(torch.cat([k, t]) for k, t in zip(self._kept, new)) if self._kept else new
        at = torch.from_numpy(self._slot[rows])
        return tuple(t[at] for t in self._kept)


def rescuable(n_components: int) -> bool:
    """Whether a pilot of ``RESCUE_PILOT[1]`` draws at most gives ``n_components`` ``RESCUE_MIN_DRAWS`` each.

    At equal weights; a symmetry average's mixture (8 or 16 versions of each component) is too large.
    """
    return RESCUE_MIN_DRAWS * n_components <= RESCUE_PILOT[1]


def check_symmetry_average(power: float, rank: int) -> None:
    """ValueError unless ``power`` is a finite number >= 0, and 0 for low-rank components (``rank`` > 0).

    A symmetry would have to turn the low-rank factors too: only independent components average.
    """
    if not (power >= 0 and np.isfinite(power)):
        raise ValueError(f"symmetry_average must be a number >= 0, got {power}")
    if power > 0 and rank:
        raise ValueError("symmetry_average needs independent components (rank 0): a symmetry would have to "
                         "turn the low-rank factors too")


def _chosen(versions: np.ndarray, n_ref: int) -> tuple[np.ndarray, np.ndarray | None]:
    """``(V, K, F)`` phi of K windows' versions -> the ``(K, F)`` of each one's version with the largest S_H.

    The largest over the first ``n_ref`` features (the whole windows' S_H). Also returns which
    version ``(K,)`` (the identity, version 0, on ties), or None for V = 1.
    """
    if len(versions) == 1:
        return versions[0], None
    choice = versions[..., :n_ref].max(axis=2).argmax(axis=0)
    return chosen_windows(versions, choice), choice


def lifted(phi: np.ndarray, floor: float, blocks: int = 1, pixels: int = 0) -> np.ndarray:
    """Return ``(K, F)`` features, each row whose largest entry is below ``floor`` scaled up to it.

    With ``blocks`` > 1, each of the row's ``blocks`` equal blocks (the whole window's S_H and
    each region's) is lifted on its own. The last ``pixels`` columns (the image flag and the
    window's cells, with ``image_features``) are left as they are.
    """
    if not floor > 0:
        return phi
    if pixels:
        return np.concatenate([lifted(phi[:, :-pixels], floor, blocks), phi[:, -pixels:]], axis=1)
    k, f = phi.shape
    b = phi.reshape(k, blocks, f // blocks)
    top = b.max(axis=2, keepdims=True)
    scale = np.where((top > 0) & (top < floor), floor / np.where(top > 0, top, 1.0), 1.0)
    return (b * scale).astype(phi.dtype).reshape(k, f)


def with_cells(phi: np.ndarray, occupied: np.ndarray, image_features: int, gate: float, n_ref: int) -> np.ndarray:
    """Append the image inputs to unlifted S_H.

    ``(K, F)`` S_H (the first ``n_ref`` the whole windows') and grids ``(K, H, W)`` bool ->
    ``(K, F + 1 + H * W)`` float32 with ``image_features`` (else phi): the flag, 1 where the
    window's largest S_H is at least ``gate`` (as like a reference as the training maps are to
    one another: the network may read its image) and 0 elsewhere, then the cells (1 = occupied).
    """
    if not image_features:
        return phi
    flag = (phi[:, :n_ref].max(axis=1, initial=0.0) >= gate).astype(phi.dtype)[:, None]
    return np.concatenate([phi, flag, occupied.reshape(len(occupied), -1).astype(phi.dtype)], axis=1)
