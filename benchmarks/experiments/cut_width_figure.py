"""Picture of what ``cut_width`` does on MPEG-7: traced contours with and without slit bridging.

    python benchmarks/experiments/cut_width_figure.py [--data ../shared/data/mpeg7] \\
        [--out docs/images/cut_width.png]

Top row: the outer contour as traced (it runs into every slit). Bottom row: with
``cut_width=0.06`` (slits narrower than 6 % of sqrt(area) and at least 3x as long as wide
are bridged). The last columns are shapes whose narrow concavities are wedges, not slits,
and stay as they are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from shapegrasp.contour import contour_from_mask
from shapegrasp.datasets import read_mask

FILES = [
    "device9-4",
    "device9-16",
    "device9-6",
    "device6-1",
    "device6-12",
    "spring-3",
    "lizzard-1",
    "cup-1",
    "horse-1",
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default="../shared/data/mpeg7")
    p.add_argument("--out", default="docs/images/cut_width.png")
    p.add_argument("--cut-width", type=float, default=0.06)
    args = p.parse_args()
    data = Path(args.data)
    if not data.is_dir():
        raise SystemExit(f"{data} not found: MPEG-7 is not shipped with shapegrasp")
    fig, axes = plt.subplots(2, len(FILES), figsize=(2.0 * len(FILES), 4.4))
    for j, name in enumerate(FILES):
        mask = read_mask(data / f"{name}.gif")
        for i, w in enumerate((0.0, args.cut_width)):
            c = contour_from_mask(mask, cut_width=w)
            ax = axes[i, j]
            ax.fill(c[:, 0], c[:, 1], color="0.85")
            ax.plot(c[:, 0], c[:, 1], "k-", lw=0.6)
            ax.set_aspect("equal")
            ax.invert_yaxis()
            ax.axis("off")
            if i == 0:
                ax.set_title(name, fontsize=9)
    axes[0, 0].text(
        -0.15,
        0.5,
        "as traced",
        transform=axes[0, 0].transAxes,
        rotation=90,
        va="center",
        ha="right",
        fontsize=9,
    )
    axes[1, 0].text(
        -0.15,
        0.5,
        f"cut_width={args.cut_width}",
        transform=axes[1, 0].transAxes,
        rotation=90,
        va="center",
        ha="right",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(args.out)


if __name__ == "__main__":
    main()
