"""Table and plot of the prior learning from observed tracks (the JSONs of scripts/people.sh).

Usage: python scripts/plot_learning.py OUT_DIR [--png docs/learning.png]
       [--heat SCENE_DIR MODEL --heat-png docs/learning_heat.png]   (the prior's heat map as it learns)
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

SCENES = ("eth", "hotel", "zara01", "zara02")
FRACTIONS = ("0", "0.1", "0.3", "1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--png", type=Path, default=Path("docs/learning.png"))
    ap.add_argument("--heat", nargs=2, metavar=("SCENE_DIR", "MODEL"))
    ap.add_argument("--heat-png", type=Path, default=Path("docs/learning_heat.png"))
    args = ap.parse_args()
    if args.heat:
        heat_figure(Path(args.heat[0]), args.heat[1], args.heat_png)
    rows = {}
    for s in SCENES:
        for f in FRACTIONS:
            p = args.out / f"learn_{s}_{f}.json"
            if p.exists():
                d = json.loads(p.read_text())["rows"]
                model = next(k for k in d if k.endswith("(the node's defaults)"))
                upper = next(k for k in d if "upper reference" in k)
                rows[s, f] = (d[model], d[upper], d["clearance"])
    print("| scene | observed share of the reference half | AUC tracked | recall (m) | upper reference AUC tracked "
          "| clearance AUC tracked |\n|---|---|---|---|---|---|")
    for (s, f), (m, u, c) in rows.items():
        print(f"| {s} | {float(f) * 100:.0f} % | {m['auc_tracked']:.3f} | {m['recall_m']:.2f} | "
              f"{u['auc_tracked']:.3f} | {c['auc_tracked']:.3f} |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), dpi=120)
    for i, s in enumerate(SCENES):
        fs = [f for f in FRACTIONS if (s, f) in rows]
        if not fs:
            continue
        x = [100 * float(f) for f in fs]
        c = f"C{i}"
        axes[0].plot(x, [rows[s, f][0]["auc_tracked"] for f in fs], "o-", color=c, label=s)
        axes[0].axhline(rows[s, fs[0]][1]["auc_tracked"], color=c, ls="--", lw=0.8)
        axes[1].plot(x, [rows[s, f][0]["recall_m"] for f in fs], "o-", color=c, label=s)
    axes[0].set(xlabel="% of the reference half observed", ylabel="heat-map AUC inside the tracked area",
                title="AUC (dashed: upper reference)")
    axes[1].set(xlabel="% of the reference half observed", ylabel="path recall (m, lower is better)",
                title="recall")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png)
    print(f"\nwrote {args.png}")


def heat_figure(scene: Path, model_path: str, png: Path) -> None:
    """Draw the default prediction's heat map with 0, 10, 30 and 100 % of the reference half observed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from octnet_core.maps import read_map_server_yaml
    from octnet_core.methods import load_model
    from octnet_core.prediction import PredictionSettings, predict, prediction_heat
    from octnet_core.tracks import read_tracks

    m = read_map_server_yaml(scene / "map.yaml")
    ref = read_tracks(scene / "tracks.csv", "reference")
    test = read_tracks(scene / "tracks.csv", "test")
    model = load_model(model_path)
    order = np.random.default_rng(0).permutation(len(ref))  # as evaluate-tracks --observed-fraction, --seed 0
    fig, axes = plt.subplots(1, len(FRACTIONS), figsize=(3.2 * len(FRACTIONS), 3.6), dpi=110)
    h, w = m.shape
    for ax, f in zip(axes, FRACTIONS):
        pick = np.sort(order[:int(round(float(f) * len(ref)))])
        settings = PredictionSettings()
        p = predict(model, m, settings, 0, observed=[ref[i].xy for i in pick])
        heat = prediction_heat(p, settings)
        heat = np.where(m.blocked(), np.nan, heat)
        ax.imshow(heat, origin="lower", cmap="magma", interpolation="nearest")
        for t in test:
            g = m.world_to_grid(t.xy)
            ax.plot(g[:, 0], g[:, 1], color="cyan", lw=0.3, alpha=0.4)
        ax.set_title(f"{float(f) * 100:.0f} % observed", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlim(0, w)
        ax.set_ylim(0, h)
    fig.suptitle(f"{scene.name}: the prior's heat map as it learns (cyan: test-half people, never observed)",
                 fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
