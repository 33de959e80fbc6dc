"""The methods compared with OCTNet, by name: where their shipped models are, how any model file is
loaded, and how each generates valid trajectories for a map (rejection; the GAN and CVAE also get
the paper's least-overlap fallback)."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ModelFileError
from .maps import OccupancyMap
from .sampler import sample_with_fallback

#: every trainable method; ``octnet`` alone means the shipped default model (octnet-normal)
METHODS = ("octnet-normal", "octnet-laplace", "unconditional", "gan", "cvae", "nearest-map")
FALLBACK_METHODS = ("gan", "cvae")


#: the method of the shipped default model: the best row of the comparison (docs/RESULTS.md)
DEFAULT_METHOD = "cvae"


def shipped_model_path(method: str) -> Path:
    """The model of ``method`` shipped inside the package (``octnet``: the default model)."""
    from importlib.resources import files

    if method == "octnet":
        method = DEFAULT_METHOD
    if method not in METHODS:
        raise ValueError(f"unknown method '{method}'; choose from {', '.join(METHODS)}")
    return Path(str(files("octnet_core") / "data" / "models" / f"{method}.json"))


def default_model_path() -> Path:
    """The shipped default model (used when no model or method is named)."""
    return shipped_model_path(DEFAULT_METHOD)


def load_model(path: str | Path):
    """Any model file of the project: an OCTNet (the core format), or a GAN, CVAE or nearest-map
    model (``octnet-generator`` format, its ``method`` named in the JSON)."""
    from .model import OCTNet, model_paths

    st, js = model_paths(path)
    try:
        meta = json.loads(js.read_text())
    except (OSError, json.JSONDecodeError):
        return OCTNet.load(path)  # it names what is missing or unreadable
    if not isinstance(meta, dict) or meta.get("format") != "octnet-generator":
        return OCTNet.load(path)
    from .cvae import CVAEModel
    from .gan import GANModel
    from .generators import FORMAT_VERSION
    from .nearest import NearestMapModel

    if meta.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{js}: format version {meta.get('format_version')}, this octnet reads {FORMAT_VERSION}")
    kinds = {"gan": GANModel, "cvae": CVAEModel, "nearest-map": NearestMapModel}
    kind = kinds.get(meta.get("method"))
    if kind is None:
        raise ModelFileError(f"{js}: unknown method '{meta.get('method')}'")
    if not st.exists():
        raise ModelFileError(f"model weights {st} are missing")
    try:
        return kind.from_files(meta, st)
    except (KeyError, TypeError) as e:
        raise ModelFileError(f"{js}: metadata lacks or mistypes {e}") from None


def method_of(model) -> str:
    """The method name of a loaded model (an OCTNet: ``unconditional`` or ``octnet-<family>``)."""
    name = getattr(model, "method", None)
    if isinstance(name, str) and name:
        return name
    return f"octnet-{model.config.distribution}" if model.config.conditional else "unconditional"


@dataclass(frozen=True)
class Generation:
    """One method's trajectories for one map ``(K, P, 2)`` in the map frame (cells for
    Occ-Traj120 maps), candidates drawn and valid, and how many of the K came from the fallback."""

    trajectories: np.ndarray
    attempts: int
    valid: int
    fallback: int

    @property
    def accept_rate(self) -> float:
        return self.valid / self.attempts if self.attempts else 0.0


def generate(model, method: str, m: OccupancyMap, n: int, n_points: int = 50, seed: int | None = 0,
             max_attempts: int = 20000, temperature: float | None = None, fallback_draws: int = 3000) -> Generation:
    """Up to ``n`` trajectories of ``model`` for ``m`` (the model's window shape): valid ones by
    rejection; for the GAN and CVAE, a shortfall is filled by the least-overlap candidates of
    ``fallback_draws`` more draws (the paper's fallback)."""
    if m.shape != model.window_shape:
        raise ValueError(f"map '{m.name}' is {m.shape[0]}x{m.shape[1]} cells; this model takes "
                         f"{model.window_shape[0]}x{model.window_shape[1]}-cell maps (larger maps are "
                         "tiled by the ROS predictor)")
    draw = model.map_drawer(m, seed, temperature)
    res, fb = sample_with_fallback(draw, model.embedding, m, n, n_points, max_attempts,
                                   fallback_draws if method in FALLBACK_METHODS else 0)
    return Generation(m.grid_to_world(res.trajectories), res.attempts, res.valid, fb)

