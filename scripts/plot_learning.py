"""Table and plot of the prior learning from observed tracks (the JSONs of scripts/people.sh).

Usage: python scripts/plot_learning.py OUT_DIR [--png docs/learning.png]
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
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
