"""Make the pictures of docs/results.md from the bundled toy data.

    python examples/readme_figures.py [OUT_DIR]    (default: docs/images)

* models.png      — the analogue of the paper's Fig. 2(b): each class's mean shape and shapes
                    along its first two principal directions;
* completion.png  — the analogue of Fig. 5: one partly hidden contour completed as the three
                    most probable classes (observed part solid, inferred part dashed).
"""

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from shapegrasp.contour import resample
from shapegrasp.datasets import load_toys
from shapegrasp.library import ShapeLibrary
from shapegrasp.plot import plot_completion, plot_model_modes, save

ap = argparse.ArgumentParser(description="Make the pictures of docs/results.md.")
ap.add_argument("out_dir", nargs="?", default="docs/images", help="(default: docs/images)")
out = Path(ap.parse_args().out_dir)  # `--help` was taken for a folder and written into
out.mkdir(parents=True, exist_ok=True)
contours, labels = load_toys()
train = [i for i in range(len(labels)) if i % 3 != 2]
lib = ShapeLibrary(allow_reflection=True, rng=0).fit(
    [contours[i] for i in train], [labels[i] for i in train]
)

names = ["compass", "teddy", "mug", "wrench"]
fig = Figure(figsize=(6.4, 2.9 * len(names)), layout="constrained")
for r, name in enumerate(names):
    axes = [fig.add_subplot(len(names), 2, 2 * r + k + 1) for k in range(2)]
    plot_model_modes(lib.models_[name], title=name, axes=axes)
fig.suptitle(
    "Mean shape (red); -2, -1 s.d. (green), +1, +2 s.d. (blue) along the first two "
    "principal directions",
    fontsize=9,
)
save(fig, out / "models.png")

# a held-out compass with 35% of its boundary hidden, completed as the top three classes
held_out = labels.index("compass") + 2
ring = np.roll(resample(contours[held_out], 240), -30, axis=0)
visible = [ring[: int(240 * 0.65)]]
comps = lib.complete(visible, top=3)
fig = Figure(figsize=(3.2 * (len(comps) + 1), 3.4))
ax = fig.add_subplot(1, len(comps) + 1, 1)
ax.plot(*visible[0].T, color="k", lw=2)
ax.set_title("visible boundary", fontsize=9)
ax.set_aspect("equal")
ax.invert_yaxis()
for j, comp in enumerate(comps):
    plot_completion(comp, ax=fig.add_subplot(1, len(comps) + 1, j + 2))
save(fig, out / "completion.png")
print(f"wrote {out / 'models.png'} and {out / 'completion.png'}")
