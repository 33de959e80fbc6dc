"""The ``octnet`` command: train, generate, evaluate, plot.

User mistakes (missing files, wrong formats, bad values) print one line ``octnet: error: ...`` and
exit with status 2; no traceback.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import OctnetError
from .methods import METHODS as TRAINABLE
from .outputs import Staged, check_output
from .prediction import PredictionSettings
from .refine import (DEFAULT_CLEARANCE, DEFAULT_REACH, DEFAULT_STEPS, MAX_STEPS as MAX_REFINE_STEPS, Refinement,
                     refinement)
from .windows import DEFAULT_CELL_SIZE

EXIT_USAGE = 2
MAX_NUM = 100_000  # trajectories per map at most
MAX_POINTS = 10_000  # points per trajectory at most
MAX_OUTPUT_POINTS = 10_000_000  # trajectories x points of one map at most (160 MB of coordinates)
MAX_ATTEMPTS = 10_000_000


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: one line, status 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def _int_in(lo: int, hi: int):
    """Return an argparse type: an integer in ``[lo, hi]``, else a one-line error naming the bound."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi:,}], got '{text}'") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi:,}], got {v:,}")
        return v

    return parse


def _float_where(ok: Callable[[float], bool], what: str) -> Callable[[str], float]:
    """Return an argparse type: a finite number for which ``ok`` holds, else a one-line error naming ``what``."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got '{text}'") from None
        if not (np.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text}")
        return v

    return parse


_nonneg_float = _float_where(lambda v: v >= 0, "a number >= 0")
_positive_float = _float_where(lambda v: v > 0, "a positive number")
_ema_decay = _float_where(lambda v: 0 <= v < 1, "a number from 0 to below 1")  # OCTNetConfig.ema_decay's range
_image_dropout = _float_where(lambda v: 0 <= v <= 0.9, "a number from 0 to 0.9")  # OCTNetConfig.image_dropout's range


def _ids_for(args) -> list[str]:
    from .datasets import list_ids, read_ids

    ids = read_ids(args.ids) if args.ids else list_ids(args.dataset)
    known = set(list_ids(args.dataset))
    missing = [i for i in ids if i not in known]
    if missing:
        raise OctnetError(f"{args.ids}: {len(missing)} id(s) not in {args.dataset}, e.g. '{missing[0]}'")
    return ids


# --- train ------------------------------------------------------------------------------------
#: train flags that set a config field of the same name (dest), for every method that has it
SETTING_FLAGS = {"steps": "--steps", "per_map": "--nearest-per-map", "epochs": "--epochs",
                 "n_components": "--components", "rank": "--rank", "width": "--width", "depth": "--depth",
                 "dropout": "--dropout",
                 "n_basis": "--basis", "ridge": "--ridge", "augment": "--augment",
                 "maps_per_batch": "--maps-per-batch", "trajectories_per_map": "--trajectories-per-map",
                 "lr": "--lr", "weight_decay": "--weight-decay", "ema_decay": "--ema-decay",
                 "bn_eps": "--bn-eps", "bn_momentum": "--bn-momentum",
                 "bn_recalibrate": "--no-bn-recalibrate", "scale_floor": "--scale-floor",
                 "temperature": "--temperature", "seed": "--seed",
                 "exclude_self": "--exclude-self", "feature_floor_quantile": "--feature-floor-quantile",
                 "scene_symmetries": "--scene-symmetries", "map_symmetries": "--map-symmetries",
                 "symmetry_search": "--symmetry-search",
                 "symmetry_average": "--symmetry-average",
                 "exclude_own_scene": "--exclude-own-scene", "scene_weight": "--scene-weight",
                 "zoom_weight": "--zoom-weight", "whiten": "--whiten",
                 "hausdorff_length_scale": "--hausdorff-length-scale", "feature_regions": "--feature-regions",
                 "feature_noise": "--feature-noise", "target_noise": "--target-noise",
                 "image_features": "--image-features", "image_dropout": "--image-dropout",
                 "image_gate_margin": "--image-gate-margin"}


def cmd_train(args) -> int:
    from .datasets import load_environments, read_ids
    from .methods import UnknownSettings, method_named
    from .persistence import model_paths

    check_output(model_paths(args.out)[1], "--out")
    if not args.dataset and not args.scene:
        raise OctnetError("give --dataset (Occ-Traj120) or --scene MAP_YAML TRACKS_CSV (or both)")
    if args.zoom:
        from .scenes import check_zoom_factors

        if not args.dataset:
            raise OctnetError("--zoom draws the --dataset maps larger: give --dataset")
        try:
            check_zoom_factors(args.zoom)
        except ValueError as e:
            raise OctnetError(f"--{e}") from None
    for flag, value, needs, what in (("--zoom-weight", args.zoom_weight, args.zoom, "--zoom"),
                                     ("--scene-weight", args.scene_weight, args.scene, "--scene")):
        if value is not None and not needs:
            print(f"octnet: warning: {flag} weighs the {what} windows, and there are none without {what}",
                  file=sys.stderr)
    if args.image_dropout and not args.image_features:
        print("octnet: warning: --image-dropout drops the image of --image-features, and there is none without it",
              file=sys.stderr)
    if args.image_gate_margin is not None and not args.image_features:
        print("octnet: warning: --image-gate-margin sets the gate of --image-features, and there is none without it",
              file=sys.stderr)
    if args.image_features and not (args.phi_model or args.image_dropout):
        raise OctnetError("--image-features needs --phi-model MODEL (a model without them, trained on the same maps, "
                          "for the windows unlike the training maps) or --image-dropout")
    if args.phi_model and not args.image_features:
        raise OctnetError("--phi-model is for --image-features")
    ids = _ids_for(args) if args.dataset else []
    val_ids = read_ids(args.val_ids) if args.val_ids else []
    overlap = set(ids) & set(val_ids)
    if overlap:
        raise OctnetError(f"{len(overlap)} map(s) are in both --ids and --val-ids, e.g. '{sorted(overlap)[0]}': "
                          "validation maps must stay out of training")
    method = args.method or f"octnet-{args.dist or 'normal'}"
    if args.dist and method != f"octnet-{args.dist}":
        raise OctnetError(f"--dist {args.dist} contradicts --method {method}")
    entry = method_named(method)
    settings = {k: getattr(args, k) for k in SETTING_FLAGS if getattr(args, k) is not None}
    try:
        config = entry.make_config(**settings)
    except UnknownSettings as e:
        flags = [SETTING_FLAGS.get(n, n) for n in e.names]
        raise OctnetError(f"{', '.join(flags)} do{'es' if len(flags) == 1 else ''} not apply to {method}") from None
    except ValueError as e:
        raise OctnetError(f"invalid settings for {method}: {e}") from None
    if val_ids and not args.dataset:
        raise OctnetError("--val-ids needs --dataset")
    log = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    train = load_environments(args.dataset, ids) if args.dataset else []
    val = load_environments(args.dataset, val_ids) if val_ids else None
    zoom_seed = config.seed if args.zoom_seed is None else args.zoom_seed
    if args.zoom_seed is not None and not args.zoom:
        print("octnet: warning: --zoom-seed picks the --zoom windows, and there are none without --zoom",
              file=sys.stderr)
    if args.zoom:
        train += _zoomed_environments(args.zoom, zoom_seed, train, log, args.zoom_windows)
    train += _scene_environments(args, train[0].map.shape if train else (40, 40), log)
    progress = not args.quiet and sys.stderr.isatty()
    extra = {}
    if args.phi_model:
        from .methods import load_model

        extra["phi_model"] = load_model(args.phi_model)  # fit_octnet checks that it can serve
    model = entry.fit_function(train, val, config, progress=progress, log=log,
                               checkpoint=args.out if args.checkpoint else None, **extra)
    model.info["method"] = method
    if args.zoom:
        model.info["zoom"] = {"factors": args.zoom, "seed": zoom_seed, "windows_per_map": args.zoom_windows}
    if args.scene:
        model.info["scenes"] = [{"map": m, "tracks": t, "split": args.scene_split, "cell_size": args.scene_cell_size}
                                for m, t in args.scene]
    model.info["command"] = " ".join(["octnet"] + sys.argv[1:]) if sys.argv[0].endswith("octnet") else None
    st, js = model.save(args.out)
    print(f"{method}: trained on {len(train)} maps in {model.info['train_seconds']:.0f} s; wrote {js} and {st}")
    return 0


def _scene_environments(args, shape: tuple[int, int], log) -> list:
    """Return the training windows of every ``--scene MAP_YAML TRACKS_CSV`` (see :mod:`octnet_core.scenes`)."""
    from .scenes import read_scene, scene_environments

    if shape[0] != shape[1]:
        raise OctnetError(f"scenes are cut into square windows; the dataset's maps are {shape[0]}x{shape[1]}")
    out = []
    for map_yaml, tracks_csv in args.scene or []:
        scene = read_scene(map_yaml, tracks_csv, args.scene_split)
        envs = scene_environments(scene, args.scene_cell_size, shape[0], args.scene_stride)
        if not envs:
            raise OctnetError(f"{map_yaml}: no {shape[0]}x{shape[0]} window of {args.scene_cell_size:g} m cells has "
                              "three track runs in its free space")
        log(f"scene {scene.name}: {len(envs)} windows of {args.scene_cell_size:g} m cells, "
            f"{sum(len(e.trajectories) for e in envs)} track runs from {len(scene.tracks)} people")
        out += envs
    return out


def _zoomed_environments(factors: list[int], seed: int, train: list, log, per_map: int = 1) -> list:
    """Return ``per_map`` windows of each training map, larger (``--zoom``; :func:`.scenes.zoomed_environments`)."""
    from .scenes import zoomed_environments

    shape = train[0].map.shape
    envs = zoomed_environments(train, tuple(factors), seed, shape[0], per_map=per_map)
    log(f"zoom: {len(envs)} windows of the {len(train)} maps drawn {'/'.join(map(str, factors))} times larger")
    return envs


# --- generate ---------------------------------------------------------------------------------
def _maps_for_generate(args):
    from .datasets import load_environment
    from .maps import read_map

    if args.map:
        m = read_map(args.map)
        units = "m" if Path(args.map).suffix.lower() in (".yaml", ".yml") else "cells"
        return [(Path(args.map).name if units == "m" else m.name, m, None)], units
    if not (args.dataset and args.ids):
        raise OctnetError("give --map FILE, or --dataset DIR with --ids FILE")
    return [(i, (e := load_environment(args.dataset, i)).map, e.trajectories) for i in _ids_for(args)], "cells"


def _model_for(method: str | None, path: str | None, search: str | None = None, average: float | None = None,
               tiled: bool = False):
    """Load the model a command names.

    (model, method name): ``path`` if given (any model file), else the shipped model of
    ``method`` (no method: the shipped default). ``search`` ``on``/``off`` overrides the
    model's ``symmetry_search`` and ``average`` its ``symmetry_average`` where its config has
    them (None: the model's own). ``tiled``: the command predicts on maps tiled as the node tiles
    them, so ``search`` None is the node's default (``TILED_SYMMETRY_SEARCH``), not the model's.
    """
    from .methods import load_model, shipped_model_path
    from .prediction import TILED_SYMMETRY_SEARCH

    if tiled and search is None:  # the node's default, not the model's
        search = "on" if TILED_SYMMETRY_SEARCH else "off"

    model = load_model(path if path else shipped_model_path(method or "octnet"))
    found = model.method
    if method and path and found.split("-")[0] != method.split("-")[0]:
        raise OctnetError(f"--model {path} is a '{found}' model, not '{method}'")
    if search is not None:
        model = _searching(model, search == "on")
    if average is not None and hasattr(model.config, "symmetry_average"):
        model.config = dataclasses.replace(model.config, symmetry_average=float(average))
    return model, method or found


def _rescuing(model, value: float | None, name: str, warn: bool = True):
    """Return ``model`` with ``rescue_temperature`` = ``value`` where it is an OCTNet model (None: as it is).

    A copy with its own config, the same arrays. Other models come back as they are, with a warning
    naming ``name`` if ``warn``.
    """
    if value is None:
        return model
    if not hasattr(model.config, "rescue_temperature"):
        if warn:
            print(f"octnet: warning: --rescue-temperature applies to OCTNet models; ignored for {name}",
                  file=sys.stderr)
        return model
    try:
        config = dataclasses.replace(model.config, rescue_temperature=value)
    except ValueError as e:
        raise OctnetError(f"--rescue-temperature: {e}") from None
    model = copy.copy(model)  # the same arrays, its own config
    model.config = config
    return model


def _searching(model, search: bool):
    """Return ``model`` drawing with ``symmetry_search`` = ``search`` (a copy, the same arrays, where it differs)."""
    if not hasattr(model.config, "symmetry_search") or model.config.symmetry_search == search:
        return model
    model = copy.copy(model)
    model.config = dataclasses.replace(model.config, symmetry_search=search)
    return model


def _search_flag(parser, tiled: bool = False) -> None:
    """Add the symmetry flags; ``tiled``: also the flags of a prediction on a tiled map."""
    parser.add_argument("--symmetry-search", choices=("on", "off"),
                        help="draw for each window in whichever of its 8 symmetries is most like a reference "
                             "(octnet, nearest-map; where --symmetry-average is 0; default: on a map tiled as "
                             "the node tiles it, the node's on; on an Occ-Traj120 window, the model's own setting)")
    parser.add_argument("--symmetry-average", type=_nonneg_float, metavar="POWER",
                        help="octnet: draw each window from all 8 of its symmetries' mixtures at once, each "
                             "weighted by its largest S_H to POWER (0: off, --symmetry-search decides; default: "
                             "on a map tiled as the node tiles it, the node's 1; on an Occ-Traj120 window, the "
                             "model's own setting)")
    if not tiled:
        return
    parser.add_argument("--unknown-as-open", choices=("on", "off"),
                        help="with the symmetry average, on a map tiled as the node tiles it: also read the "
                             "map's unknown cells as open space and average both readings (default: on, the "
                             "node's unknown_as_open)")
    parser.add_argument("--cut-at-unknown", choices=("on", "off"),
                        help="on a map tiled as the node tiles it: a sampled path that runs on into unknown "
                             "space or off the map is cut where it leaves the known free space instead of "
                             "rejected (default: on, the node's cut_at_unknown)")
    parser.add_argument("--rescue-components", choices=("on", "off"),
                        help="octnet, on a map tiled as the node tiles it: draw a component whose pilot draws in a "
                             "window are all invalid hotter there, up to the model's rescue_temperature (default: "
                             "off, the node's rescue_components; a single map always uses the model's own)")
    parser.add_argument("--stable-windows", choices=("on", "off"),
                        help="on a map tiled as the node tiles it: windows on a lattice fixed in the map's "
                             "frame, each drawing from a random stream of its own keyed by the seed and its place, "
                             "so that a changed or grown map re-draws only the windows it changes (default: on, "
                             "the node's stable_windows; off: one stream on the map's own grid)")
    parser.add_argument("--coarse-scale", type=float, metavar="X",
                        help="on a map tiled as the node tiles it: also tile it at X times the model cell size "
                             "and pool those windows' samples (0 or 1: one scale; default: the node's "
                             "coarse_scale, 2)")
    parser.add_argument("--min-cell-size", type=_nonneg_float, metavar="C",
                        help="on a map tiled as the node tiles it: where no window gives a valid path at the model "
                             "cell size, draw again at half of it, halved again while none does, down to C metres "
                             "(default: the node's min_cell_size, 0.1; 0: never)")
    parser.add_argument("--min-obstacle-area", type=_nonneg_float, metavar="A",
                        help="on a map tiled as the node tiles it: read occupied specks (8-connected groups of "
                             "occupied cells) smaller than A m^2 as free, a SLAM map's noise (default: the node's "
                             "min_obstacle_area, 0.005: one cell of a 0.05 m map; 0: every occupied cell is an "
                             "obstacle)")
    parser.add_argument("--unknown-hole-area", type=_nonneg_float, metavar="A",
                        help="on a map tiled as the node tiles it: read holes of unknown in free space (8-connected "
                             "groups of unknown cells with no occupied neighbour, clear of the map's edge) smaller "
                             "than A m^2 as free (default: the node's unknown_hole_area, 0.1; 0: every unknown "
                             "cell blocks)")


def _consensus_flags(parser) -> None:
    """Add the heat map's consensus flags (``octnet_core.consensus``; the node's defaults)."""
    parser.add_argument("--consensus-power", type=_nonneg_float, metavar="G",
                        help="the heat map weighs each sample by (2 a)^G, a its heading's agreement with the other "
                             "windows' samples near it (0: every sample counts 1; default: the node's "
                             "consensus_power, 4)")
    parser.add_argument("--consensus-blur", type=_float_where(lambda v: v > 0, "a number > 0"), metavar="M",
                        help="metres (Gaussian sigma) the other windows' samples reach that agreement (default: "
                             "the node's consensus_blur, 8)")
    parser.add_argument("--clearance-power", type=_float_where(lambda v: 0 <= v <= 10, "a number in [0, 10]"),
                        metavar="B", help="the heat map's model density times each cell's clearance from walls to "
                                          "the power B (0: the density alone; default: the node's clearance_power, 1)")
    parser.add_argument("--clearance-cap", type=_nonneg_float, metavar="M",
                        help="metres a cell's clearance counts at most in that shaping (0: no cap; default: the "
                             "node's clearance_cap, 3)")
    parser.add_argument("--blur-per-clearance", type=_float_where(lambda v: 0 <= v <= 10, "a number in [0, 10]"),
                        metavar="K", help="the heat map's blur of the model's samples grows to K times each cell's "
                                          "clearance where that is more than the blur, up to 2 m (0: the blur "
                                          "everywhere; default: the node's blur_per_clearance, 0.25)")


def cmd_generate(args) -> int:
    from .evaluation import FALLBACK_DRAWS
    from .methods import method_named, sample_map
    from .plotting import plot_map
    from .prediction import TILED_SYMMETRY_SEARCH

    out_path = check_output(args.out, "--out")
    plot_path = check_output(args.plot, "--plot") if args.plot is not None else None
    if plot_path is not None and plot_path.resolve() == out_path.resolve():
        raise OctnetError("--out and --plot name the same file")
    if args.num * args.points > MAX_OUTPUT_POINTS:
        raise OctnetError(f"--num {args.num} x --points {args.points} is more than {MAX_OUTPUT_POINTS:,} points "
                          "per map; ask for fewer")
    maps, units = _maps_for_generate(args)
    model, method = _model_for(args.method, args.model, args.symmetry_search, args.symmetry_average)
    model = _rescuing(model, args.rescue_temperature, method)
    # maps tiled as the node tiles them search as the node does unless --symmetry-search says otherwise
    tiled_model = model if args.symmetry_search is not None else _searching(model, TILED_SYMMETRY_SEARCH)
    entry = method_named(model.method)
    if args.fallback and not entry.fallback:
        print(f"octnet: warning: --fallback is the paper's protocol for gan and cvae; ignored for {method}",
              file=sys.stderr)
    if args.temperature is not None and not entry.temperature:
        print(f"octnet: warning: --temperature applies to OCTNet models; ignored for {method}", file=sys.stderr)
    out = {"units": units, "method": method, "maps": {}}
    summary = []
    for key, m, truth in maps:
        t = time.perf_counter()
        if units == "cells" and m.shape == model.window_shape:  # an Occ-Traj120 map: one window at its own cells
            r = sample_map(model, m, args.num, args.points, seed=args.seed, max_attempts=args.max_attempts or 20000,
                           temperature=args.temperature,
                           fallback_draws=FALLBACK_DRAWS if entry.fallback and args.fallback else 0,
                           refine=_refinement(args))
            extra = {}
        else:  # tiled as the node tiles it, with the node's settings: the same prior for the same seed
            r, extra, hint = _tiled(tiled_model, m, key, args)
            if hint:
                print(f"octnet: warning: {key}: {hint}", file=sys.stderr)
        ms = 1000 * (time.perf_counter() - t)
        out["maps"][key] = {"trajectories": [np.round(t, 4).tolist() for t in r.trajectories],
                            "accept_rate": round(r.accept_rate, 4), "fallback": r.fallback, **extra}
        summary.append((key, len(r.trajectories), r.fallback, r.attempts, r.accept_rate, ms,
                        extra.get("specks_read_as_free", 0), extra.get("holes_read_as_free", 0)))
        if r.fallback:
            print(f"octnet: warning: {key}: {r.fallback} of {len(r.trajectories)} trajectories are the "
                  f"least-overlap fallback (not valid): fewer were valid within {args.max_attempts or 20000} attempts",
                  file=sys.stderr)
        elif not extra and len(r.trajectories) < args.num:
            print(f"octnet: warning: {key}: only {len(r.trajectories)} of {args.num} trajectories were valid "
                  f"within {args.max_attempts or 20000} attempts", file=sys.stderr)
    with Staged() as staged:  # all outputs or none
        staged.path(out_path).write_text(json.dumps(out))
        if plot_path is not None:
            key, m, truth = maps[0]
            trajs = [np.asarray(t) for t in out["maps"][key]["trajectories"]]
            plot_map(m, trajs, staged.path(plot_path), title=f"{key}: {len(trajs)} generated trajectories",
                     truth=truth)
    for key, n, fb, att, rate, ms, specks, holes in summary[:20]:
        kind = f"{n - fb} valid + {fb} fallback trajectories" if fb else f"{n} valid trajectories"
        print(f"{key}: {method}: {kind} of {args.points} points, {att} drawn "
              f"(acceptance {100 * rate:.1f} %), {ms:.0f} ms"
              + (f", {specks} occupied specks read as free" if specks else "")
              + (f", {holes} holes of unknown read as free" if holes else ""))
    if len(summary) > 20:
        print(f"... and {len(summary) - 20} more maps")
    print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else "") + f" (units: {units})")
    return 0


def _tiled_settings(args) -> dict:
    """Return a tiled prediction's symmetry and unknown-cell settings: the flags where given, else the node's."""
    from .prediction import PredictionSettings

    node = PredictionSettings()
    out = {}
    for name in ("unknown_as_open", "cut_at_unknown", "rescue_components", "stable_windows"):  # on|off flags
        flag = getattr(args, name)
        out[name] = getattr(node, name) if flag is None else flag == "on"
    out.update(_node_or_flags(args, ("symmetry_average", "coarse_scale", "min_cell_size", "min_obstacle_area",
                                     "unknown_hole_area", "consensus_power", "consensus_blur", "clearance_power",
                                     "clearance_cap", "blur_per_clearance")))  # the last five: evaluate-tracks' only
    out.update(refine_steps=args.refine_steps, refine_clearance=args.refine_clearance, refine_reach=args.refine_reach)
    return out


def _refine_flags(p: argparse.ArgumentParser) -> None:
    """Add the sampler's nudge flags (``octnet_core.refine``; in model cells; the node's defaults)."""
    p.add_argument("--refine-steps", type=_int_in(0, MAX_REFINE_STEPS), default=DEFAULT_STEPS,
                   help="nudge candidates off the walls in this many steps before the validity check "
                        "(octnet_core.refine; every method alike; 0: the paper's sampler, curves as drawn)")
    p.add_argument("--refine-clearance", type=_nonneg_float, default=DEFAULT_CLEARANCE,
                   help="model cells from a wall's face the nudged points should keep (0: no nudge)")
    p.add_argument("--refine-reach", type=_float_where(lambda v: v >= 0 or v == -1, "a number >= 0, or -1"),
                   default=DEFAULT_REACH,
                   help="model cells a candidate may reach into walls (or out of its window) and still be nudged; "
                        "a deeper one is rejected as drawn (0: only curves in free space move; -1: every candidate)")


def _refinement(args) -> Refinement | None:
    """Return the nudge of the ``--refine-*`` flags (None: off)."""
    return refinement(args.refine_steps, args.refine_clearance, args.refine_reach)


def _tiled(model, m, key: str, args):
    """Predict on a map of any size as the node does: (generation, summary, a warning if no path was valid)."""
    from .methods import Generation
    from .prediction import NoFreeSpaceError, PredictionSettings, predict, prediction_warning

    try:
        settings = PredictionSettings(model_cell_size=args.cell_size, trajectories_per_window=args.per_window,
                                      points_per_trajectory=args.points, body_radius=args.body_radius,
                                      max_attempts=args.max_attempts or PredictionSettings().max_attempts,
                                      temperature=args.temperature or 0.0,
                                      **{**_tiled_settings(args), "consensus_power": 0.0})  # no heat map: no weights
    except ValueError as e:
        raise OctnetError(str(e)) from None
    try:
        p = predict(model, m, settings, args.seed)
    except NoFreeSpaceError as e:
        raise OctnetError(f"map '{key}': {e}") from None
    # the routes the node publishes (window samples joined across windows, at most max_paths)
    return (Generation(p.paths, p.attempts, p.valid, 0),
            {"windows": p.n_windows, "cell_size": p.cell_size, "per_window": args.per_window,
             "window_samples": len(p.trajectories), "routes": p.n_routes, "windows_read_both": p.n_read_both,
             "samples_cut_at_unknown": p.n_cut, "coarse_windows": p.n_coarse_windows,
             "coarse_cell_size": p.coarse_cell_size, "specks_read_as_free": p.n_specks,
             "holes_read_as_free": p.n_holes, "requested_cell_size": p.requested_cell_size or p.cell_size},
            prediction_warning(p, settings) or None)


# --- evaluate ---------------------------------------------------------------------------------
EVAL_METHODS = ("octnet",) + TRAINABLE + ("floor",)


def _overrides(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        name, sep, path = item.partition("=")
        if not sep or name not in TRAINABLE or not path:
            raise OctnetError(f"--model-for takes NAME=PATH with NAME one of {', '.join(TRAINABLE)}, got '{item}'")
        out[name] = path
    return out


def cmd_evaluate(args) -> int:
    from .datasets import load_environments
    from .evaluation import ModelMethod, evaluate, markdown_table, tails_table

    json_path = check_output(args.json, "--json") if args.json is not None else None
    methods = [s.strip() for s in args.methods.split(",") if s.strip()]
    bad = [m for m in methods if m not in EVAL_METHODS]
    if bad or not methods:
        raise OctnetError(f"unknown method '{bad[0] if bad else ''}'; choose from {', '.join(EVAL_METHODS)}")
    if args.train_dataset:
        print("octnet: warning: --train-dataset is no longer used (nearest-map is a shipped model)", file=sys.stderr)
    paths = _overrides(args.model_for)
    if args.model:
        paths.setdefault("octnet", args.model)
    envs = load_environments(args.dataset, _ids_for(args))
    if any(not e.trajectories for e in envs):
        raise OctnetError("every evaluated map needs its trajectories file")
    models = {name: _model_for(None if name == "octnet" else name, paths.get(name), args.symmetry_search,
                                  args.symmetry_average)[0]
              for name in methods if name != "floor"}  # all loaded first: a bad path fails before any run
    # the baselines beside OCTNet draw as they are, as with --temperature
    models = {name: _rescuing(m, args.rescue_temperature, name, warn=False) for name, m in models.items()}
    eval_ids = {e.id for e in envs}
    for name, model in models.items():
        if eval_ids & set(model.info.get("train_ids") or []):
            print(f"octnet: warning: some evaluated maps are among the {name} model's training maps",
                  file=sys.stderr)
    results = {}
    for name in methods:
        t = time.perf_counter()
        if name == "floor":
            method, label = "floor", name
        else:
            model = models[name]
            source = Path(paths[name]).name if name in paths else ("default model" if name == "octnet" else "shipped")
            method = ModelMethod(model, "", temperature=args.temperature, max_attempts=args.max_attempts,
                                 refine=_refinement(args), oversample=args.oversample)
            label = f"{name} ({source}" + (", paper's fallback)" if method.fallback_draws else ")")
            method.name = label
        results[label] = evaluate(method, envs, args.num, args.points, args.seed)
        if name != "floor":
            results[label]["oversample"] = args.oversample
        print(f"{name}: {time.perf_counter() - t:.0f} s", file=sys.stderr)
    kept = (f"the {args.num} most representative of up to {args.num * args.oversample} valid" if args.oversample > 1
            else f"{args.num} trajectories")
    print(f"{len(envs)} maps, {kept} per map at {args.points} tau, seed {args.seed}; "
          "distances in cells; ground truth at its raw waypoints\n")
    print(markdown_table(results))
    print("\nTails over the maps (MTD hausdorff per map):\n")
    print(tails_table(results))
    if json_path is not None:
        with Staged() as staged:
            staged.path(json_path).write_text(json.dumps(results, indent=1))
    return 0


# --- evaluate-tracks ----------------------------------------------------------------------------
def cmd_evaluate_tracks(args) -> int:
    from .maps import moved_in_frame, read_map_server_yaml, shifted_grid
    from .prediction import PredictionSettings
    from .track_eval import SCORES, summarise_bootstrap
    from .tracks import read_tracks

    json_path = check_output(args.json, "--json") if args.json is not None else None
    m = read_map_server_yaml(args.map)
    held = [t.xy for t in read_tracks(args.tracks, args.split)]
    other = {"test": "reference", "reference": "test"}.get(args.split)
    reference = [t.xy for t in read_tracks(args.tracks, other)] if other else None
    model, method = _model_for(args.method, args.model, args.symmetry_search, args.symmetry_average, tiled=True)
    observed = _observed_tracks(args)
    settings = PredictionSettings(**_tiled_settings(args))
    seeds = [args.seed + k for k in range(args.seeds)]
    pads = list(range(args.grid_phases))
    # stable_windows' lattice is fixed in the frame, so padding does not move it: the map and everyone
    # on it move together in the frame instead
    move = "frame" if settings.stable_windows else "grid"

    def placed(pad: int) -> tuple:
        """Return the map at grid phase ``pad``, and the held-out, reference and observed tracks on it."""
        if move == "grid":
            return shifted_grid(m, pad), held, reference, observed
        there, d = moved_in_frame(m, pad)
        return there, [x + d for x in held], None if reference is None else [x + d for x in reference], \
            [x + d for x in observed]

    runs = [_tracks_run(*placed(pad), model, method, settings, seed, args, pad, _phase_name(move))
            for pad in pads for seed in seeds]
    node = dataclasses.asdict(PredictionSettings())
    changed = {k: v for k, v in dataclasses.asdict(settings).items() if v != node[k]}  # the row keeps its name
    if changed:
        print("the model's row: " + ", ".join(f"{k} {v}" for k, v in changed.items()) + " (flags; the node's "
              "defaults otherwise)\n")
    cols = ["auc_free", "auc_tracked", "top10_share", "recall_m", "recall_1m", "precision_m", "paths"]
    names = list(runs[0]["rows"])
    if len(runs) == 1:
        rows = runs[0]["rows"]
    else:  # the mean of each score over the seeds (and grid phases)
        rows = {name: {c: float(np.mean([r["rows"][name][c] for r in runs])) for c in cols} for name in names}
        phases = f" and {_phase_name(move)}s 0-{pads[-1]}" if len(pads) > 1 else ""
        print(f"the mean over seeds {seeds[0]}-{seeds[-1]}{phases}:\n")
    print("| prior | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 1))
    for name, r in rows.items():
        print(f"| {name} | " + " | ".join(f"{r[c]:g}" if c == "paths" else f"{r[c]:.3f}" for c in cols) + " |")
    if len(runs) > 1:
        each = ", ".join(f"seed {r['seed']}" + (f" {_phase_name(move)} {r['pad']}" if len(pads) > 1 else "")
                         for r in runs)
        print(f"\nthe model's row at each ({each}):\n")
        for c in ("auc_tracked", "recall_m"):
            print(f"- {c}: " + " / ".join(f"{r['rows'][names[0]][c]:.3f}" for r in runs))
    spread = None
    if args.bootstrap and held:
        values = np.concatenate([r["scores"].draws(args.bootstrap) for r in runs])
        spread = summarise_bootstrap(names, values, 0.95)
        spread["seeds"], spread["grid_phases"] = seeds, pads
        _print_bootstrap(spread, len(seeds), len(pads))
    if json_path is not None:
        by_seed = [{"seed": r["seed"], "grid_phase": r["pad"], "segment_length_m": r["segment_length"],
                    "note": r["note"], "rows": r["rows"]} for r in runs]
        with Staged() as staged:
            staged.path(json_path).write_text(json.dumps({"map": str(args.map), "tracks": str(args.tracks),
                                                          "split": args.split,
                                                          "segment_length_m": float(np.mean(
                                                              [r["segment_length"] for r in runs])),
                                                          "blur_m": args.blur, "observed": args.observed,
                                                          "observed_split": args.observed_split,
                                                          "observed_fraction": args.observed_fraction,
                                                          "observed_tracks": len(observed), "method": method,
                                                          "model": str(args.model) if args.model else None,
                                                          "seed": args.seed, "seeds": seeds, "grid_phases": pads,
                                                          "grid_phases_move": move,
                                                          "prediction": dataclasses.asdict(settings),
                                                          "changed_from_node_defaults": changed,
                                                          "rows": rows, "by_seed": by_seed,
                                                          "bootstrap": spread, "bootstrap_scores": list(SCORES)},
                                                         indent=1))
    return 0


def _phase_name(move: str) -> str:
    """Name what ``--grid-phases`` varies: the grid's phase (the map padded) or the placement (all moved)."""
    return "grid phase" if move == "grid" else "placement"


def _tracks_run(m, held, reference, observed, model, method: str, settings, seed: int, args, pad: int = 0,
                phase: str = "grid phase") -> dict:
    """Predict on ``m`` at ``seed`` as the node does, score it and the baselines; print the run's note.

    ``held``, ``reference``, ``observed``: tracks ``(T, 2)`` metres on ``m``.
    ``{"seed", "pad", "note", "segment_length", "scores", "rows"}``: ``scores`` the
    ``track_eval.PriorScores`` of the model and the baselines on ``m`` (for the bootstrap's draws),
    ``rows`` their scores, the model's first; ``m`` is the map at ``--grid-phases``' ``pad``: with
    ``pad`` cells of unknown added below and to the left (``maps.shifted_grid``), or with
    ``stable_windows`` moved ``pad`` cells in the frame with the tracks (``maps.moved_in_frame``);
    ``phase`` names which, for the run's note (:func:`_phase_name`).
    """
    from .prediction import NoFreeSpaceError, predict, prediction_heat, prediction_warning
    from .track_eval import Prior, PriorScores, baselines, segment_length

    try:
        p = predict(model, m, settings, seed, observed=observed)
        # as the node: the published paths (routes) and the heat map of every valid sample
        paths, samples, heat = p.paths, list(p.trajectories), prediction_heat(p, settings, args.blur)
        coarse = f" and {p.n_coarse_windows} of {p.coarse_cell_size:g} m" if p.n_coarse_windows else ""
        note = (f"{p.n_windows - p.n_coarse_windows} windows of {p.cell_size:g} m cells{coarse}, "
                f"{len(samples)} samples, {p.n_routes} routes, {p.n_read_both} windows with unknown cells read both "
                f"ways, {p.n_cut} samples cut at unknown space")
        if observed:
            note += f", {len(observed)} observed tracks ({p.n_observed} runs through windows)"
        if p.n_specks:
            note += f", {p.n_specks} occupied specks read as free"
        if p.n_holes:
            note += f", {p.n_holes} holes of unknown read as free"
        warning = prediction_warning(p, settings)
        if warning:
            print(f"octnet: warning: {Path(args.map).name}: {warning}", file=sys.stderr)
    except NoFreeSpaceError as e:
        paths, samples, heat, note = [], [], np.zeros(m.shape), f"no prediction: {e}"
    length = segment_length(paths)
    priors = [Prior(f"{method} (the node's defaults)", paths, heat)]
    priors += baselines(m, paths, reference, seed)
    scores = PriorScores(m, priors, held, length, args.blur, seed)
    rows = scores.rows()
    at = (f" at seed {seed}" if args.seeds > 1 else "") + (f", {phase} {pad}" if args.grid_phases > 1 else "")
    print(f"{Path(args.map).name}{at}: {len(held)} held-out people ({args.split or 'all'}), {len(paths)} predicted "
          f"paths ({note}), segments of {length:.1f} m, heat maps blurred {args.blur:g} m\n")
    return {"seed": seed, "pad": pad, "note": note, "segment_length": length, "scores": scores, "rows": rows}


def _print_bootstrap(spread: dict, n_seeds: int = 1, n_phases: int = 1) -> None:
    """Print ``track_eval.bootstrap``'s intervals: each row's, then the model's row minus each other row."""
    from .track_eval import SCORES

    cols = list(SCORES)

    def span(v, sign=False):
        f = "{:+.3f}" if sign else "{:.3f}"
        return "" if np.isnan(v[0]) else f"{f.format(v[0])} to {f.format(v[1])}"

    seed = (f"pooled over {n_seeds} seeds, so the prediction's seed is in them" if n_seeds > 1 else
            "the prediction's own seed is not in them")
    phase = (f"and over {n_phases} placements of the model's grid, so is where it falls on the ground"
             if n_phases > 1 else "nor where the model's grid falls on the ground" if n_seeds == 1
             else "where the model's grid falls on the ground is not")
    within = f"{seed}; {phase}"
    print(f"\n{100 * spread['level']:g} % intervals over {spread['resamples']} draws of the held-out people with "
          f"replacement ({within}):\n")
    print("| prior | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 1))
    for name, iv in spread["intervals"].items():
        print(f"| {name} | " + " | ".join(span(iv[c]) for c in cols) + " |")
    print("\nthe model's row minus each other row, on the same draws (in brackets: the share of draws on which the "
          "model's is the better):\n")
    print("| minus | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 1))
    for name, d in spread["differences"].items():
        print(f"| {name} | " + " | ".join(f"{span(d[c]['interval'], True)} ({100 * d[c]['first_better']:.0f} %)"
                                          if not np.isnan(d[c]["first_better"]) else "" for c in cols) + " |")


def _observed_tracks(args) -> list:
    """Return the ``--observed`` tracks ``(T, 2)`` metres: ``--observed-fraction`` of ``--observed-split``'s people."""
    from .tracks import read_tracks

    if not args.observed:
        if args.observed_split or args.observed_fraction != 1.0:
            raise OctnetError("--observed-split and --observed-fraction need --observed")
        return []
    tracks = read_tracks(args.observed, args.observed_split)
    if not 0.0 <= args.observed_fraction <= 1.0:
        raise OctnetError(f"--observed-fraction must be in [0, 1], got {args.observed_fraction}")
    n = int(round(args.observed_fraction * len(tracks)))
    pick = np.sort(np.random.default_rng(args.seed).permutation(len(tracks))[:n])
    return [tracks[i].xy for i in pick]


# --- complete / evaluate-completions ------------------------------------------------------------
def _completion_settings(args):
    from .completion import CompletionSettings

    kw = {k: getattr(args, k) for k in ("conditioned_per_track", "conditioned_horizon_s", "conditioned_step_s",
                                         "kinematic_share", "heading_sd", "log_speed_sd", "obstacle_tolerance")
          if getattr(args, k, None) is not None}
    if getattr(args, "walk_on", None) is not None:
        kw["walk_on"] = args.walk_on == "on"
    return CompletionSettings(**kw)


def _node_or_flags(args, names) -> dict:
    """Return each named PredictionSettings field: its flag's value where given (not None), else the node's."""
    from .prediction import PredictionSettings

    node = PredictionSettings()
    return {name: getattr(node, name) if getattr(args, name, None) is None else getattr(args, name) for name in names}


def _completion_map(m, args):
    """Return ``m`` as the node's completions read it: specks and holes read as free (``prediction.predicted_map``)."""
    from .prediction import PredictionSettings, predicted_map

    return predicted_map(m, PredictionSettings(**_node_or_flags(args, ("min_obstacle_area", "unknown_hole_area"))))[0]


def cmd_complete(args) -> int:
    from .completion import MapFrame, Observation, complete
    from .maps import read_map_server_yaml
    from .tracks import read_tracks

    out_path = check_output(args.out, "--out")
    m = read_map_server_yaml(args.map)
    tracks = read_tracks(args.track)
    if args.person is not None:
        tracks = [t for t in tracks if t.person == args.person]
        if not tracks:
            raise OctnetError(f"{args.track}: no person '{args.person}'")
    model, method = _model_for(args.method, args.model, args.symmetry_search, args.symmetry_average, tiled=True)
    s = _completion_settings(args)
    frame = MapFrame.build(_completion_map(m, args))
    t0 = time.perf_counter()
    obs = [Observation(t.t, t.xy) for t in tracks]
    done = complete(model, frame, obs, s, args.seed)
    ms = 1000 * (time.perf_counter() - t0)
    result = {"map": str(args.map), "method": method, "times_s": s.times.tolist(),
              "people": {t.person: {"paths": np.round(c.paths, 4).tolist(), "cut": c.cut.tolist(),
                                    "speed_m_s": round(c.speed, 4)} for t, c in zip(tracks, done)}}
    with Staged() as staged:
        staged.path(out_path).write_text(json.dumps(result))
        if args.plot:
            from .plotting import plot_map

            paths = [p for c in done for p in c.paths]
            plot_map(m, paths, staged.path(check_output(args.plot, "--plot")),
                     title=f"{len(tracks)} observed tracks, {len(paths)} completions ({method})",
                     truth=[t.xy for t in tracks])
    cut = sum(int(c.cut.sum()) for c in done)
    print(f"{len(tracks)} tracks completed with {s.conditioned_per_track} futures each ({cut} cut at an obstacle) "
          f"in {ms:.0f} ms -> {out_path}")
    return 0


def cmd_evaluate_completions(args) -> int:
    from .completion import CompletionSettings, History, MapFrame, complete, prior_completions
    from .completion_eval import (at_times, constant_velocity, fit_velocity_noise, min_ade_fde, noisy_velocity,
                                  track_cases)
    from .maps import read_map_server_yaml
    from .tracks import read_tracks

    json_path = check_output(args.json, "--json") if args.json is not None else None
    m = read_map_server_yaml(args.map)
    cases = track_cases(read_tracks(args.tracks, args.split), stride=args.stride)
    if not cases.observations:
        raise OctnetError(f"{args.tracks}: no run of 20 evenly spaced points to score")
    # the noisy baseline's spread: fitted on --noise-from, else the completions' defaults; the
    # completions' own motion uses the same unless --heading-sd / --log-speed-sd say otherwise
    if args.noise_from:
        heading_sd, log_speed_sd = fit_velocity_noise(track_cases([t for f in args.noise_from for t in read_tracks(f)]))
    else:
        heading_sd, log_speed_sd = CompletionSettings.heading_sd, CompletionSettings.log_speed_sd
    model, method = _model_for(args.method, args.model, args.symmetry_search, args.symmetry_average, tiled=True)
    s = _completion_settings(args)
    s = dataclasses.replace(s, heading_sd=heading_sd if args.heading_sd is None else s.heading_sd,
                            log_speed_sd=log_speed_sd if args.log_speed_sd is None else s.log_speed_sd)
    frame = MapFrame.build(_completion_map(m, args))
    k = s.conditioned_per_track

    def scored(done) -> np.ndarray:  # (N, K, F, 2); a case with fewer than K repeats its own (min unchanged)
        return np.stack([np.resize(at_times(c.paths, c.times, ft), (k, len(ft), 2)) if len(c.paths)
                         else np.full((k, len(ft), 2), np.nan) for c, ft in zip(done, cases.future_t)])

    observed = _observed_tracks(args)
    history = History(observed) if observed else None
    t0 = time.perf_counter()
    ours = complete(model, frame, cases.observations, s, args.seed, history=history)
    ms = 1000 * (time.perf_counter() - t0) / len(cases.observations)

    seen = f", {len(observed)} finished tracks of this building observed" if observed else ""
    rows = {f"{method} completions (K = {k}{seen})": scored(ours),
            f"{method} posterior alone (kinematic_share 0, K = {k})":  # the map's draws only: no walk_on either
                scored(complete(model, frame, cases.observations,
                                dataclasses.replace(s, kinematic_share=0.0, walk_on=False), args.seed)),
            f"{method} prior without conditioning (its {k} samples nearest the last position)":
                scored(prior_completions(model, frame, cases.observations, s, args.seed)),
            "constant velocity (K = 1)": constant_velocity(cases),
            f"constant velocity + heading/speed noise (K = {k})": noisy_velocity(cases, heading_sd, log_speed_sd, k,
                                                                                 args.seed)}
    table = {}
    for name, pred in rows.items():
        ade, fde = min_ade_fde(pred, cases.future)
        table[name] = {"min_ade_m": float(ade.mean()), "min_fde_m": float(fde.mean())}
    cut = float(np.mean([c.cut.mean() for c in ours]))
    print(f"{Path(args.map).name}: {len(cases.observations)} cases (8 observed + 12 future points) of "
          f"{len(set(cases.person))} people ({args.split or 'all'}); heading/speed noise {heading_sd:.3f} rad / "
          f"{log_speed_sd:.3f}" + (" (fitted on --noise-from)" if args.noise_from else "") +
          f"; {ms:.1f} ms per completion; {100 * cut:.1f} % of completions cut at an obstacle\n")
    print("| predictor | minADE (m) | minFDE (m) |\n|---|---|---|")
    for name, r in table.items():
        print(f"| {name} | {r['min_ade_m']:.3f} | {r['min_fde_m']:.3f} |")
    if json_path is not None:
        with Staged() as staged:
            staged.path(json_path).write_text(json.dumps({
                "map": str(args.map), "tracks": str(args.tracks), "split": args.split, "cases": len(cases.observations),
                "people": len(set(cases.person)), "heading_sd": heading_sd, "log_speed_sd": log_speed_sd,
                "observed": args.observed, "observed_split": args.observed_split,
                "observed_fraction": args.observed_fraction, "observed_tracks": len(observed),
                "noise_from": args.noise_from, "ms_per_completion": ms, "cut_share": cut, "rows": table}, indent=1))
    return 0


# --- plot -------------------------------------------------------------------------------------
def _plot_comparison(args) -> int:
    from .datasets import load_environments
    from .plotting import plot_comparison

    if not (args.dataset and args.ids):
        raise OctnetError("--compare needs --dataset DIR and --ids FILE (the maps, one panel row each)")
    names = [s.strip() for s in args.compare.split(",") if s.strip()]
    bad = [n for n in names if n not in ("octnet",) + TRAINABLE]
    if bad or not names:
        raise OctnetError(f"unknown method '{bad[0] if bad else ''}'; choose from {', '.join(('octnet',) + TRAINABLE)}")
    envs = load_environments(args.dataset, _ids_for(args))
    paths = _overrides(args.model_for)
    samples = {}
    for name in names:
        model, method = _model_for(None if name == "octnet" else name, paths.get(name))
        rows = []
        for e in envs:  # raw draws: no rejection, no fallback
            w = model.draws(e.map.blocked()[None], args.seed)(np.zeros(1, np.intp), args.num)[0]
            rows.append(e.map.grid_to_world(model.embedding.evaluate(w[np.isfinite(w).all(axis=1)], 50)))
        samples[name] = rows
    with Staged() as staged:
        plot_comparison([e.map for e in envs], samples, staged.path(args.out),
                        title=f"{args.num} samples per method without rejection (seed {args.seed})")
    print(f"wrote {args.out}: {len(envs)} maps x {len(names)} methods")
    return 0


def cmd_ensemble(args) -> int:
    """Write one model whose distribution is the equal-weight mixture of the models given (OCTNet, CVAE or GAN)."""
    from .conditional import WeightGenerator
    from .methods import load_model
    from .octnet import OCTNet
    from .persistence import model_paths

    check_output(model_paths(args.out)[1], "--out")
    models = [load_model(p) for p in args.models]
    first = models[0]
    for p, m in zip(args.models, models):  # (the methods' own checks say what else differs)
        joinable = isinstance(m, WeightGenerator) or (isinstance(m, OCTNet) and m.config.conditional)
        if not joinable or type(m) is not type(first):
            raise OctnetError(f"{p}: an ensemble is of trainings of one method (octnet-normal, octnet-laplace, "
                              f"cvae, gan), not {m.method}" + (f" beside {first.method}" if m is not first else ""))
    for flag, value in (("--temperature", args.temperature), ("--rescue-temperature", args.rescue_temperature)):
        if value is not None and not isinstance(first, OCTNet):
            raise OctnetError(f"{flag}: {first.method} models have no sampling temperature")
    info = {"command": " ".join(["octnet"] + sys.argv[1:]) if sys.argv[0].endswith("octnet") else None,
            "members": [str(p) for p in args.models]}
    try:
        model = type(first).ensemble(models, info)
    except ValueError as e:
        raise OctnetError(str(e)) from None
    if args.temperature is not None:
        model.config = dataclasses.replace(model.config, temperature=args.temperature)
    model = _rescuing(model, args.rescue_temperature, first.method)
    st, js = model.save(args.out)
    size = f"{model.n_components} components" if isinstance(model, OCTNet) else f"{model.n_members} networks"
    print(f"{model.method}: an ensemble of {len(models)} models ({size}); wrote {js} and {st}")
    return 0


def cmd_plot(args) -> int:
    from .maps import read_map
    from .plotting import plot_map

    check_output(args.out, "--out")
    if args.compare:
        return _plot_comparison(args)
    if not (args.map and args.trajectories):
        raise OctnetError("give --map FILE and --trajectories JSON, or --compare METHODS with --dataset and --ids")

    try:
        data = json.loads(Path(args.trajectories).read_text())
        maps = data["maps"]
    except OSError as e:
        raise OctnetError(f"cannot read {args.trajectories}: {e.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
        raise OctnetError(f"{args.trajectories}: not an 'octnet generate' JSON file") from None
    if not isinstance(maps, dict):
        raise OctnetError(f"{args.trajectories}: not an 'octnet generate' JSON file ('maps' is not an object)")
    key = args.key or next(iter(maps), None)
    if key not in maps:
        raise OctnetError(f"{args.trajectories}: no map '{key}'; it has {', '.join(list(maps)[:5])}")
    m = read_map(args.map)
    try:
        trajs = [np.asarray(t, dtype=float) for t in maps[key]["trajectories"]]
    except (KeyError, TypeError, ValueError):
        raise OctnetError(f"{args.trajectories}: map '{key}' has no list of trajectories") from None
    bad = next((i for i, t in enumerate(trajs) if t.ndim != 2 or t.shape[0] < 1 or t.shape[1] != 2
                or not np.isfinite(t).all()), None)
    if bad is not None:
        raise OctnetError(f"{args.trajectories}: trajectory {bad} of map '{key}' is not a list of finite [x, y] "
                          f"points (shape {trajs[bad].shape})")
    if trajs:
        pts = np.concatenate(trajs)
        off = m.cells_blocked(m.world_to_grid(pts)).mean()
        if off > 0.05:
            print(f"octnet plot: warning: {100 * off:.0f} % of the points lie outside {args.map}'s free space: "
                  "are these trajectories from another map?", file=sys.stderr)
    with Staged() as staged:
        plot_map(m, trajs, staged.path(args.out), title=f"{key}: {len(trajs)} trajectories")
    print(f"wrote {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="octnet", description="OCTNet trajectory priors from occupancy maps.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    t = sub.add_parser("train", help="train a model on an Occ-Traj120 folder",
                       description="Train OCTNet on the maps of an Occ-Traj120 folder.")
    t.add_argument("--dataset", help="Occ-Traj120 folder")
    t.add_argument("--ids", help="file of training map ids, one per line (default: all maps)")
    t.add_argument("--scene", nargs=2, action="append", metavar=("MAP_YAML", "TRACKS_CSV"),
                   help="also train on a real scene: a map_server map and its tracks (t,person,x,y[,split], metres "
                        "in the map frame), cut into windows; repeatable")
    t.add_argument("--scene-split", help="use only the people of this split of the scenes' tracks (default: all)")
    t.add_argument("--scene-cell-size", type=_positive_float, default=DEFAULT_CELL_SIZE,
                   help=f"metres per model cell when cutting scenes into windows (default {DEFAULT_CELL_SIZE}, "
                        "the node's default)")
    t.add_argument("--scene-stride", type=_positive_int, default=10, help="cells between scene windows (default 10)")
    t.add_argument("--zoom", type=_positive_int, nargs="+", metavar="F",
                   help="also train on one window of every --dataset map drawn F times larger (each map cell F x F "
                        "model cells; F drawn per map from the factors given, whole numbers >= 2): corridors and "
                        "open spaces as wide as a real building's at the node's cell size")
    t.add_argument("--zoom-windows", type=_positive_int, default=1, metavar="N",
                   help="with --zoom: N windows of every map drawn larger, each at its own factor (default 1)")
    t.add_argument("--zoom-seed", type=int, metavar="S",
                   help="with --zoom: the seed that picks the windows and their factors (default: --seed), so that "
                        "trainings of other --seed share one set of references (members of an ensemble)")
    t.add_argument("--val-ids", help="file of validation map ids (validation NLL per epoch; never trained on)")
    t.add_argument("--method", choices=TRAINABLE,
                   help="what to train (default: octnet-normal, or octnet-DIST with --dist)")
    t.add_argument("--dist", choices=("laplace", "normal"), help="OCTNet's component family (default normal)")
    d = "(default: the method's)"
    t.add_argument("--steps", type=_positive_int, help=f"gan/cvae: optimisation steps {d}")
    t.add_argument("--nearest-per-map", dest="per_map", type=_positive_int,
                   help=f"nearest-map: trajectories stored per reference map {d}")
    t.add_argument("--epochs", type=_positive_int, help=f"octnet: passes over the training maps {d}")
    t.add_argument("--out", required=True, help="model path: writes OUT.safetensors and OUT.json")
    t.add_argument("--checkpoint", action="store_true",
                   help="also write the model so far to OUT at every record (OCTNet: every epoch), so an "
                        "interrupted training leaves its latest model")
    t.add_argument("--components", dest="n_components", type=_positive_int, help=f"octnet: mixture components Q {d}")
    t.add_argument("--rank", type=_nonneg_int, help="octnet-normal: low-rank covariance factors per mixture "
                   f"component (0: independent weights, the paper's; more fits better, samples worse) {d}")
    t.add_argument("--whiten", action="store_const", const=True,
                   help="octnet: the network's targets are the RBF weights' principal axes (one basis for x and y), "
                        "whitened, instead of each weight standardised: independent components then vary a curve "
                        "the way trajectories vary, not one RBF weight at a time")
    t.add_argument("--width", type=_positive_int, help=f"octnet: units per hidden layer {d}")
    t.add_argument("--depth", type=_nonneg_int, help=f"octnet: dropout blocks {d}")
    t.add_argument("--dropout", type=float, help=f"octnet: dropout probability of those blocks {d}")
    t.add_argument("--basis", dest="n_basis", type=_positive_int, help=f"RBF centres M {d}")
    t.add_argument("--ridge", type=float, help=f"ridge lambda of the embedding {d}")
    t.add_argument("--augment", action="store_const", const=True,
                   help="octnet: also train on the 8 symmetries of every map (rotations/flips of map and paths)")
    t.add_argument("--exclude-self", action="store_const", const=True,
                   help="octnet: train each map on its similarities to the other references only (as a new map)")
    t.add_argument("--exclude-own-scene", action="store_const", const=True,
                   help="octnet: train each --scene window on its similarities to the references of other scenes "
                        "and Occ-Traj120 only, floor-lifted (the features a building never seen gets)")
    t.add_argument("--scene-weight", type=float, help="octnet: share of the --scene windows trained on in each "
                   "pass, drawn anew each pass (1: all, as often as an Occ-Traj120 map; less measured worse)")
    t.add_argument("--zoom-weight", type=float, help="octnet: share of the --zoom windows trained on in each "
                   "pass, drawn anew each pass; all stay references (1: all, as often as an Occ-Traj120 map; up to 4: "
                   "each several times a pass)")
    t.add_argument("--scene-symmetries", action="store_const", const=True,
                   help="octnet: train on the --scene windows in all 8 symmetries (rotations by 90 degrees and "
                        "mirrors; one drawn at random each time a window is in a batch), not as references")
    t.add_argument("--map-symmetries", action="store_const", const=True,
                   help="octnet: train on every training map in all 8 symmetries as --scene-symmetries does for "
                        "scene windows (one drawn at random each time a map is in a batch; the references stay "
                        "the maps as given)")
    t.add_argument("--symmetry-search", action="store_const", const=True,
                   help="octnet, nearest-map: draw for each window in whichever of its 8 symmetries is most like a "
                        "reference, turned back (a sampling setting saved with the model, for windows drawn as "
                        "its references are; off by default; maps tiled as the node tiles them search anyway)")
    t.add_argument("--symmetry-average", type=_nonneg_float,
                   help="octnet: draw each window from the mixtures of all 8 of its symmetries at once, each "
                        "weighted by its largest S_H to this power (a sampling setting saved with the model; "
                        "0: off, the default)")
    t.add_argument("--hausdorff-length-scale", type=_positive_float,
                   help="octnet: l_H of the features S_H = exp(-delta_H^2 / (2 l_H)), delta_H in model cells "
                        "(default: the paper's 50)")
    t.add_argument("--feature-regions", type=_positive_int,
                   help="octnet: phi also holds S_H per block of an R x R partition of the window (where in the "
                        "window it is like each reference; 1: the paper's phi, the default)")
    t.add_argument("--image-features", type=_nonneg_int,
                   help="octnet: the network also sees the window's cells through a learned convolutional encoder "
                        "with this many outputs, beside phi, for windows like a reference (0: phi alone, the "
                        "paper's and the default)")
    t.add_argument("--phi-model", metavar="MODEL",
                   help="octnet, with --image-features: windows less like a reference than the training maps are "
                        "to one another (a real building's) are drawn by this model's network, an OCTNet without "
                        "image features trained on the same maps (checked), or a model with them and such a "
                        "network (its phi network: the image network alone is trained again)")
    t.add_argument("--image-gate-margin", type=_nonneg_float, metavar="CELLS",
                   help="octnet, with --image-features: a window's image is read where its largest S_H reaches the "
                        "training maps' 5th-percentile similarity to their nearest other map, moved this many cells "
                        "further in delta_H (0: that percentile itself, the rule before) (default 1)")
    t.add_argument("--image-dropout", type=_image_dropout,
                   help="octnet, with --image-features: the share of maps trained on phi alone each step (so that "
                        "windows unlike every reference, read on phi alone, are trained for) (default 0)")
    t.add_argument("--feature-floor-quantile", type=float,
                   help="octnet: lift the features of maps unlike every reference to this quantile of the training "
                        "maps' similarity to their nearest other reference (0: off) (default: the method's)")
    t.add_argument("--maps-per-batch", type=_positive_int, help=f"maps per optimisation step {d}")
    t.add_argument("--trajectories-per-map", type=_nonneg_int,
                   help=f"trajectories drawn per map and step (octnet: 0 = all of the map's) {d}")
    t.add_argument("--lr", type=_positive_float, help="learning rate (default: octnet 1e-3, gan 1e-4, cvae 1e-3)")
    t.add_argument("--weight-decay", type=float, help=f"octnet: Adam weight decay {d}")
    t.add_argument("--ema-decay", type=_ema_decay,
                   help="octnet: keep the moving average of the weights over the steps, with this decay per step "
                        "(0.999: about the last 1,000 steps; 0: the last weights) (default 0)")
    t.add_argument("--feature-noise", type=_nonneg_float,
                   help=f"octnet: std of Gaussian noise added to phi at every training step (S_H units; 0: off) {d}")
    t.add_argument("--target-noise", type=_nonneg_float,
                   help="octnet: std of Gaussian noise added to the targets at every training step (the network's "
                        f"target units; 0: off) {d}")
    t.add_argument("--bn-eps", type=_positive_float, help=f"octnet: BatchNorm epsilon {d}")
    t.add_argument("--bn-momentum", type=_positive_float, help=f"octnet: BatchNorm momentum {d}")
    t.add_argument("--no-bn-recalibrate", dest="bn_recalibrate", action="store_const", const=False,
                   help="octnet: keep running BatchNorm statistics instead of recomputing them each epoch")
    t.add_argument("--scale-floor", type=_positive_float, help=f"octnet: floor of the component scales {d}")
    t.add_argument("--temperature", type=_positive_float,
                   help="octnet: sampling temperature stored in the model as its default (multiplies component "
                        "scales; default 1)")
    t.add_argument("--seed", type=int, help="random seed of the training (default 0)")
    t.add_argument("--quiet", action="store_true", help="no progress or log lines")
    t.set_defaults(func=cmd_train)

    fmt = argparse.ArgumentDefaultsHelpFormatter
    g = sub.add_parser("generate", help="sample valid trajectories for maps", formatter_class=fmt,
                       description="Sample valid trajectories for a map file or for listed dataset maps.")
    g.add_argument("--method", choices=TRAINABLE, help="which method's model (default: the shipped default model)")
    g.add_argument("--model", help="model path (default: the shipped model of --method)")
    _search_flag(g, tiled=True)
    g.add_argument("--map", help="an Occ-Traj120 map file or a map_server YAML")
    g.add_argument("--dataset", help="Occ-Traj120 folder (with --ids)")
    g.add_argument("--ids", help="file of map ids")
    g.add_argument("--num", type=_int_in(0, MAX_NUM), default=50,
                   help="trajectories per map, for Occ-Traj120 maps (40 x 40 cells, one window)")
    g.add_argument("--per-window", type=_int_in(1, 1000), default=PredictionSettings().trajectories_per_window,
                   help="map_server maps are tiled as the predictor node tiles them: trajectories per window "
                        "(the node's default)")
    g.add_argument("--cell-size", type=float, default=DEFAULT_CELL_SIZE,
                   help=f"tiled maps: metres per model cell (default {DEFAULT_CELL_SIZE}, the node's; 0: matched to "
                        "the map's clearance)")
    g.add_argument("--body-radius", type=float, default=PredictionSettings().body_radius,
                   help="tiled maps: metres every path keeps from blocked and unknown cells (the node's default)")
    g.add_argument("--points", type=_int_in(2, MAX_POINTS), default=50, help="points per trajectory")
    g.add_argument("--seed", type=int, default=0, help="random seed")
    g.add_argument("--max-attempts", type=_int_in(1, MAX_ATTEMPTS),
                   help="candidates drawn per map at most (default 20000); tiled maps: per window (default: the "
                        "node's 2000)")
    g.add_argument("--temperature", type=_positive_float, help="sampling temperature (OCTNet; none: the model's)")
    g.add_argument("--rescue-temperature", type=float, metavar="T",
                   help="OCTNet, single maps: a component whose pilot draws are all invalid is drawn hotter, up "
                        "to T (0: off; none: the model's; tiled maps follow --rescue-components)")
    _refine_flags(g)
    g.add_argument("--fallback", action="store_true",
                   help="gan/cvae: fill a shortfall with the least-overlap candidates of 3,000 more draws (the "
                        "paper's protocol); those are NOT valid. Without it, fewer valid trajectories than asked "
                        "is a warning")
    g.add_argument("--out", required=True, help="output JSON")
    g.add_argument("--plot", help="also write a PNG of the (first) map with its trajectories")
    g.set_defaults(func=cmd_generate)

    e = sub.add_parser("evaluate", help="score methods on held-out maps (markdown table)", formatter_class=fmt,
                       description="Score methods on held-out maps: MTD and coverage (Hausdorff, Frechet, DTW).")
    e.add_argument("--model", help="model path for the 'octnet' row (default: the shipped default model)")
    _search_flag(e)
    e.add_argument("--model-for", action="append", metavar="NAME=PATH",
                   help="a model for method NAME instead of its shipped one (repeatable)")
    e.add_argument("--dataset", required=True, help="Occ-Traj120 folder")
    e.add_argument("--ids", required=True, help="file of evaluated map ids")
    e.add_argument("--methods", default="octnet", help=f"comma-separated: {', '.join(EVAL_METHODS)}")
    e.add_argument("--train-dataset", help="unused since nearest-map ships its reference trajectories; accepted "
                   "so that older command lines still run")
    e.add_argument("--num", type=_int_in(1, MAX_NUM), default=50, help="trajectories generated per map")
    e.add_argument("--points", type=_int_in(2, MAX_POINTS), default=50, help="points per generated trajectory")
    e.add_argument("--seed", type=int, default=0, help="random seed")
    e.add_argument("--max-attempts", type=_int_in(1, MAX_ATTEMPTS), default=20000,
                   help="candidates drawn per map at most (the protocol spends them all on a hard map)")
    e.add_argument("--temperature", type=_positive_float, help="sampling temperature of OCTNet models (none: each "
                   "model's)")
    e.add_argument("--rescue-temperature", type=float, metavar="T",
                   help="OCTNet models: a component whose pilot draws in a map are all invalid is drawn hotter "
                        "there, up to T (0: off; none: each model's own)")
    _refine_flags(e)
    e.add_argument("--oversample", type=_int_in(1, 100), default=1, metavar="R",
                   help="draw up to --num x R valid trajectories per map and keep the --num most representative "
                        "(k-means on their shapes, as the node keeps its published paths); 1: the first --num "
                        "valid, the paper's protocol")
    e.add_argument("--json", help="also write the figures as JSON")
    e.set_defaults(func=cmd_evaluate)

    et = sub.add_parser("evaluate-tracks", formatter_class=fmt,
                        help="score a model's prior on a map against real tracks of people, beside baselines",
                        description="How good is this prior in my building: the node's prediction on a "
                                    "map_server map scored against recorded tracks (docs/RESULTS.md, 'Real tracks').")
    et.add_argument("--map", required=True, help="map_server YAML of the building")
    et.add_argument("--tracks", required=True, help="CSV t,person,x,y[,split] in metres in the map's frame")
    et.add_argument("--split", help="score against this split only (test: the other half, reference, is the "
                                   "upper reference)")
    et.add_argument("--method", choices=TRAINABLE, help="which method's shipped model (default: the default model)")
    et.add_argument("--model", help="model path (default: the shipped model of --method)")
    _search_flag(et, tiled=True)
    _consensus_flags(et)
    _refine_flags(et)
    et.add_argument("--blur", type=_positive_float, default=0.5, help="heat maps' Gaussian blur, metres")
    et.add_argument("--seed", type=int, default=0, help="random seed (prediction, baselines, ties)")
    et.add_argument("--json", help="also write the figures as JSON")
    et.add_argument("--bootstrap", type=_int_in(0, 100_000), default=200, metavar="N",
                    help="also give 95 %% intervals of the scores, and of the model's row minus each other row, over "
                         "N draws of the held-out people with replacement per seed (0: off)")
    et.add_argument("--grid-phases", type=_int_in(1, 100), default=1, metavar="P",
                    help="also predict (and draw the baselines) on the map at P - 1 more placements of the "
                         "model's grid on the ground: with stable_windows (the default, whose lattice is fixed in "
                         "the frame) the map and the people moved together by 1 ... P - 1 cells along its axes in "
                         "the frame; without, the map with 1 ... P - 1 rows and columns of unknown cells added "
                         "below and to the left, the same ground on a grid that falls elsewhere (10 on a 0.05 m "
                         "map: every phase of the 0.25 m and 0.5 m tilings); the table gives the mean over them "
                         "and the intervals pool their draws, as with --seeds")
    et.add_argument("--seeds", type=_int_in(1, 1000), default=1, metavar="K",
                    help="predict (and draw the baselines) at seeds --seed ... --seed + K - 1: the table gives the "
                         "mean over them, and the intervals pool their draws, so they hold the prediction's own "
                         "randomness too")
    et.add_argument("--observed", help="CSV of finished tracks of people seen in this building (t,person,x,y[,split]):"
                                       " the prediction learns from them, as the node from observed_tracks/complete")
    et.add_argument("--observed-split", help="with --observed: only the people of this split")
    et.add_argument("--observed-fraction", type=float, default=1.0,
                    help="with --observed: this share of its people, drawn with --seed (default 1)")
    et.set_defaults(func=cmd_evaluate_tracks)

    def completion_flags(c) -> None:
        c.add_argument("--method", choices=TRAINABLE, help="which method's shipped model (default: the default model)")
        c.add_argument("--model", help="model path (default: the shipped model of --method)")
        _search_flag(c)
        c.add_argument("--conditioned-per-track", type=_int_in(1, 1000), help="completions per track (default 20)")
        c.add_argument("--conditioned-horizon-s", type=_positive_float, help="seconds ahead (default 4.8)")
        c.add_argument("--conditioned-step-s", type=_positive_float, help="seconds between poses (default 0.4)")
        c.add_argument("--kinematic-share", type=float, help="share of candidates from the person's own motion "
                                                             "(default 0.9)")
        c.add_argument("--heading-sd", type=float, help="radians of heading spread of those (default 0.25)")
        c.add_argument("--log-speed-sd", type=float, help="spread of the log speed (default 0.25)")
        c.add_argument("--obstacle-tolerance", type=float, help="metres a completion may reach into blocked cells "
                                                                "(imprecise maps; default 0: free space only)")
        c.add_argument("--walk-on", choices=("on", "off"), help="one completion walks straight on at the person's "
                       "heading and speed, turning only round obstacles (default on)")
        c.add_argument("--min-obstacle-area", type=_nonneg_float, metavar="A",
                       help="read occupied specks (8-connected groups of occupied cells) smaller than A m^2 as free, "
                            "a SLAM map's noise (the node's min_obstacle_area; default 0.005: one cell of a 0.05 m "
                            "map; 0: every occupied cell is an obstacle)")
        c.add_argument("--unknown-hole-area", type=_nonneg_float, metavar="A",
                       help="read holes of unknown in free space (groups of unknown cells with no occupied "
                            "neighbour, clear of the map's edge) smaller than A m^2 as free (the node's "
                            "unknown_hole_area; default 0.1; 0: every unknown cell blocks)")
        c.add_argument("--seed", type=int, default=0, help="random seed")

    cp = sub.add_parser("complete", formatter_class=fmt, help="complete observed tracks of people on a map",
                        description="Where will this person go: futures of each observed track in a CSV "
                                    "(t,person,x,y, metres in the map's frame), as the node publishes on "
                                    "predicted_paths/conditioned.")
    cp.add_argument("--map", required=True, help="map_server YAML")
    cp.add_argument("--track", required=True, help="CSV t,person,x,y[,split]: each person's track so far")
    cp.add_argument("--person", help="only this person of the CSV")
    cp.add_argument("--out", required=True, help="output JSON: times and completions per person")
    cp.add_argument("--plot", help="also write a PNG of the map, the tracks and their completions")
    completion_flags(cp)
    cp.set_defaults(func=cmd_complete)

    ec = sub.add_parser("evaluate-completions", formatter_class=fmt,
                        help="score completions against where real people went (minADE/minFDE), beside baselines",
                        description="Every 8 observed + 12 future points of each person in the tracks CSV: the "
                                    "completions' minADE and minFDE over K, beside constant velocity, constant "
                                    "velocity with heading and speed noise, and the prior without conditioning.")
    ec.add_argument("--map", required=True, help="map_server YAML")
    ec.add_argument("--tracks", required=True, help="CSV t,person,x,y[,split]")
    ec.add_argument("--split", help="score only the people of this split")
    ec.add_argument("--noise-from", action="append", metavar="TRACKS_CSV",
                    help="fit the heading and speed noise (of the noisy baseline and the completions' own motion) "
                         "on these tracks (repeatable: other scenes' tracks)")
    ec.add_argument("--stride", type=_positive_int, default=1, help="step between scored cases of a person")
    ec.add_argument("--observed", help="CSV of finished tracks of people seen in this building: the completions "
                                       "follow them where they pass (as the node does with observed_tracks/complete)")
    ec.add_argument("--observed-split", help="with --observed: only the people of this split")
    ec.add_argument("--observed-fraction", type=float, default=1.0,
                    help="with --observed: this share of its people, drawn with --seed (default 1)")
    ec.add_argument("--json", help="also write the figures as JSON")
    completion_flags(ec)
    ec.set_defaults(func=cmd_evaluate_completions)

    en = sub.add_parser("ensemble", formatter_class=fmt, help="join trainings of one method into one model (a deep "
                        "ensemble)",
                        description="Write one model whose distribution is the equal-weight mixture of the models "
                                    "given: trainings of one recipe ('octnet train --seed S'), checked. OCTNet: on "
                                    "the same references ('--zoom-seed Z' with one Z); their image networks (all "
                                    "networks, for models without an image) are joined into one mixture, and a phi "
                                    "network they share serves once. CVAE, GAN: each draw comes from one member, "
                                    "the members taking turns in a random order.")
    en.add_argument("models", nargs="+", metavar="MODEL", help="model files (path with or without .json), two or more")
    en.add_argument("--temperature", type=_positive_float,
                    help="OCTNet: the ensemble's sampling temperature (default: the first model's)")
    en.add_argument("--rescue-temperature", type=float, metavar="T",
                    help="OCTNet: a component all of whose pilot draws in a window are invalid is drawn there at "
                         "twice the temperature, again while that fails, up to T (0: off; default: the first "
                         "model's)")
    en.add_argument("--out", required=True, help="output path (writes OUT.safetensors and OUT.json)")
    en.set_defaults(func=cmd_ensemble)

    pl = sub.add_parser("plot", help="draw generated trajectories on their map", formatter_class=fmt,
                        description="Draw trajectories from an 'octnet generate' JSON on a map.")
    pl.add_argument("--map", help="the map file the trajectories were generated for")
    pl.add_argument("--trajectories", help="JSON written by 'octnet generate'")
    pl.add_argument("--key", help="map key in the JSON (default: the first)")
    pl.add_argument("--compare", metavar="METHODS",
                    help="instead: raw samples (no rejection) of these comma-separated methods' shipped models "
                         "on the --dataset/--ids maps, a panel per map and method (the paper's Fig. 5)")
    pl.add_argument("--dataset", help="with --compare: Occ-Traj120 folder")
    pl.add_argument("--ids", help="with --compare: file of map ids")
    pl.add_argument("--num", type=_int_in(1, MAX_NUM), default=50, help="with --compare: samples per map and method")
    pl.add_argument("--model-for", action="append", metavar="NAME=PATH",
                    help="with --compare: a model for method NAME instead of its shipped one (repeatable)")
    pl.add_argument("--seed", type=int, default=0, help="with --compare: random seed")
    pl.add_argument("--out", required=True, help="PNG to write")
    pl.set_defaults(func=cmd_plot)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (OctnetError, ValueError) as e:
        print(f"octnet {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:  # the machine's, not the user's: a full disk, a file that vanished
        print(f"octnet {args.command}: error: {e.strerror or e}" + (f": {e.filename}" if e.filename else ""),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("octnet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
