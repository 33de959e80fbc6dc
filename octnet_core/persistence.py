"""Model files of every method: arrays in safetensors, metadata in JSON, never a pickle.

A model ``STEM`` is two files, ``STEM.safetensors`` and ``STEM.json``. The JSON holds
``format`` (``octnet-model``), ``version``, ``method`` (a registry name, see
:mod:`octnet_core.methods`), ``config`` (the method's config dataclass, nested dataclasses as
nested objects), ``window_shape`` ``[H, W]`` cells, ``info`` (the training record) and what a
method adds (e.g. ``reference_ids``). Reading validates all of it strictly: an unknown config
key, a wrong type, a missing or mis-shaped array is a :class:`~octnet_core.errors.ModelFileError`
naming the file. Files of version 1 (before one format served every method) are read too.
Both files are written atomically (temporary file, then rename).
"""
from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from .errors import ModelFileError

FORMAT = "octnet-model"
FORMAT_VERSION = 2


def model_paths(path: str | Path) -> tuple[Path, Path]:
    """``model``, ``model.json`` or ``model.safetensors`` -> (safetensors path, JSON path)."""
    p = Path(path)
    if p.suffix in (".json", ".safetensors"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".safetensors"), p.with_name(p.name + ".json")


@dataclass(frozen=True)
class ModelFile:
    """A model file pair as read: its metadata (validated, current version) and its arrays."""

    meta: dict
    arrays: dict[str, np.ndarray]
    json_path: Path
    weights_path: Path

    @property
    def method(self) -> str:
        """The registry name of the method that wrote it."""
        return self.meta["method"]

    @property
    def window_shape(self) -> tuple[int, int]:
        """(H, W) cells of the maps the model takes."""
        h, w = self.meta["window_shape"]
        return int(h), int(w)

    def config(self, config_type: type):
        """Return the ``config`` object as a ``config_type`` dataclass (strict, see :func:`config_from_dict`)."""
        return config_from_dict(config_type, self.meta.get("config"), str(self.json_path))

    def array(self, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        """Array ``name``, checked against ``shape`` (None: any)."""
        if name not in self.arrays:
            raise ModelFileError(f"{self.weights_path}: missing array '{name}'")
        a = self.arrays[name]
        if shape is not None and tuple(a.shape) != tuple(shape):
            raise ModelFileError(f"{self.weights_path}: array '{name}' has shape {tuple(a.shape)}, "
                                 f"the metadata says {tuple(shape)}")
        return a

    def field(self, name: str, kind: type | tuple[type, ...]):
        """Metadata entry ``name``, which must be of ``kind``."""
        v = self.meta.get(name)
        if not isinstance(v, kind) or isinstance(v, bool) and bool not in _as_tuple(kind):
            raise ModelFileError(f"{self.json_path}: '{name}' must be {_kind_name(kind)}, got {v!r:.60}")
        return v

    def members(self, prefix: str) -> int:
        """How many ensemble members the arrays hold under ``prefix`` + ``N.`` (0: none, a single network).

        The members must be numbered 0..N-1, two or more (:class:`ModelFileError` otherwise).
        """
        found = {k[len(prefix):].split(".")[0] for k in self.arrays if k.startswith(prefix)}
        numbers = {int(n) for n in found if n.isdigit()}
        if found and (numbers != set(range(len(found))) or len(found) < 2):
            raise ModelFileError(f"{self.weights_path}: ensemble members {sorted(found)} under '{prefix}' are not "
                                 "numbered 0..N-1, two or more")
        return len(found)

    def load_state(self, module, prefix: str = "net.") -> None:
        """Load the arrays named ``prefix*`` into a torch module, every key and shape matching."""
        import torch

        state = {k[len(prefix):]: torch.from_numpy(v.copy()) for k, v in self.arrays.items() if k.startswith(prefix)}
        try:
            module.load_state_dict(state, strict=True)
        except RuntimeError as e:
            first = str(e).splitlines()[0] if str(e) else "mismatch"
            raise ModelFileError(f"{self.weights_path}: network weights do not match the metadata ({first})") from None


def module_arrays(module, prefix: str = "net.") -> dict[str, np.ndarray]:
    """Return a torch module's state as named numpy arrays, for :func:`write_model`."""
    return {prefix + k: v.detach().cpu().numpy() for k, v in module.state_dict().items()}


def write_model(path: str | Path, method: str, config, window_shape: tuple[int, int],
                arrays: dict[str, np.ndarray], info: dict, **extra) -> tuple[Path, Path]:
    """Write a model file pair.

    Write ``path.safetensors`` (``arrays``) and ``path.json`` (metadata; ``extra`` entries are
    added to it), each atomically. Returns (safetensors path, JSON path).
    """
    st, js = model_paths(path)
    st.parent.mkdir(parents=True, exist_ok=True)
    # safetensors writes the raw buffer: a Fortran-ordered array would come back scrambled
    tensors = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "method": method,
            "config": dataclasses.asdict(config), "window_shape": [int(v) for v in window_shape],
            **extra, "weights_file": st.name, "info": info}
    text = json.dumps(meta, indent=1)
    with _atomic(st) as tmp:
        save_file(tensors, str(tmp), metadata={"format": FORMAT, "version": str(FORMAT_VERSION)})
    with _atomic(js) as tmp:
        tmp.write_text(text)
    return st, js


def read_model(path: str | Path) -> ModelFile:
    """Read and validate a model file pair (any method); version 1 metadata is upgraded."""
    st, js = model_paths(path)
    if not js.exists() or not st.exists():
        raise ModelFileError(f"model not found: need {js} and {st}")
    try:
        meta = json.loads(js.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelFileError(f"{js}: not a readable JSON model description ({e})") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{js}: not an octnet model file (a JSON object is expected)")
    meta = _upgrade(meta, js)
    if meta.get("version") != FORMAT_VERSION:
        raise ModelFileError(f"{js}: model format version {meta.get('version')!r} is not supported "
                             f"(this octnet reads versions 1 and {FORMAT_VERSION}); retrain or upgrade")
    if not isinstance(meta.get("method"), str) or not meta["method"]:
        raise ModelFileError(f"{js}: 'method' must name the model's method")
    shape = meta.get("window_shape")
    if not (isinstance(shape, list) and len(shape) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in shape)):
        raise ModelFileError(f"{js}: 'window_shape' must be [rows, cols], two positive integers, got {shape!r:.60}")
    if not isinstance(meta.get("info", {}), dict):
        raise ModelFileError(f"{js}: 'info' must be an object")
    try:
        arrays = load_file(str(st))
    except (OSError, SafetensorError) as e:
        raise ModelFileError(f"{st}: not a readable safetensors file ({e})") from None
    return ModelFile(meta, arrays, js, st)


def config_from_dict(config_type: type, d, where: str):
    """Build a config dataclass from JSON, strictly.

    Build the dataclass ``config_type`` from ``d``, strictly: every key must be a field, every
    value of the field's type (nested dataclasses from nested objects); missing keys take their
    defaults; the dataclass's own checks apply. Errors name ``where``.
    """
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: 'config' must be an object, got {type(d).__name__}")
    hints = typing.get_type_hints(config_type)
    known = {f.name: f for f in dataclasses.fields(config_type)}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ModelFileError(f"{where}: the {config_type.__name__} has no setting(s) {', '.join(unknown)}")
    values = {}
    for name, v in d.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = config_from_dict(hint, v, f"{where}: {name}")
        elif not _matches(v, hint):
            raise ModelFileError(f"{where}: setting '{name}' must be {_hint_name(hint)}, got {v!r:.60}")
        else:
            values[name] = float(v) if hint is float else v
    try:
        return config_type(**values)
    except (TypeError, ValueError) as e:
        raise ModelFileError(f"{where}: invalid {config_type.__name__}: {e}") from None


def _matches(v, hint) -> bool:
    """Whether a JSON value fits a type hint of a config field (int, float, bool, str, X | None)."""
    args = typing.get_args(hint)
    if args:  # a union such as float | None
        return any(_matches(v, a) for a in args)
    if hint is type(None):
        return v is None
    if hint is bool:
        return isinstance(v, bool)
    if hint is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if hint is float:
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    return isinstance(v, hint)


def _hint_name(hint) -> str:
    args = typing.get_args(hint)
    if args:
        return " or ".join(_hint_name(a) for a in args)
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string", type(None): "null"}
    return names.get(hint, f"a {getattr(hint, '__name__', hint)}")


def _as_tuple(kind) -> tuple:
    return kind if isinstance(kind, tuple) else (kind,)


def _kind_name(kind) -> str:
    return " or ".join(f"a {k.__name__}" for k in _as_tuple(kind))


class _atomic:
    """Write a file atomically.

    ``with _atomic(path) as tmp``: write ``tmp``; on success it replaces ``path``, on error it
    is removed and ``path`` is untouched.
    """

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self) -> Path:
        fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)
        os.close(fd)
        self.tmp = Path(name)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


# --- version 1 (before one format served every method) ------------------------------------------
_V1_MDN_KEYS = ("distribution", "n_components", "width", "depth", "dropout", "scale_floor", "bn_eps", "bn_momentum")


def _upgrade(meta: dict, js: Path) -> dict:
    """Upgrade version 1 metadata to the current layout.

    Version 1 metadata (``octnet-model`` v1 for OCTNet, ``octnet-generator`` v1 for the GAN,
    CVAE and nearest map) -> the current layout; anything else is returned as it is.
    """
    fmt = meta.get("format")
    if fmt == FORMAT and meta.get("version") == 1:
        c = meta.get("config")
        if not isinstance(c, dict):
            raise ModelFileError(f"{js}: incomplete version 1 metadata (no config)")
        c = dict(c)
        mdn = {k: c.pop(k) for k in _V1_MDN_KEYS if k in c}
        method = f"octnet-{mdn.get('distribution', 'normal')}" if c.get("conditional", True) else "unconditional"
        return {**{k: v for k, v in meta.items() if k != "mdn"}, "version": FORMAT_VERSION, "method": method,
                "config": {**c, "mdn": mdn}}
    if fmt == "octnet-generator":
        if meta.get("format_version") != 1:
            raise ModelFileError(f"{js}: format version {meta.get('format_version')!r}, this octnet reads 1")
        out = {k: v for k, v in meta.items() if k not in ("format_version", "out_dim")}
        out.update(format=FORMAT, version=FORMAT_VERSION)
        if meta.get("method") == "nearest-map" and isinstance(meta.get("config"), dict):
            info = meta.get("info") if isinstance(meta.get("info"), dict) else {}
            out["config"] = {**meta["config"], "per_map": info.get("per_map", 100)}
        return out
    if fmt != FORMAT:
        raise ModelFileError(f"{js}: not an octnet model file (format {fmt!r})")
    return meta
