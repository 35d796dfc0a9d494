"""correspond_many throughput on 1 vs 2 rayon threads (run twice, once per setting).

    RAYON_NUM_THREADS=1 python benchmarks/bench_threads.py
    RAYON_NUM_THREADS=2 python benchmarks/bench_threads.py

10,000 PLSD + COPAP pairs among 100 MPEG-7 shapes (every 14th); prints pairs and seconds.
rayon fixes its pool size at first use, hence one process per setting.
"""

import sys
import time
from pathlib import Path

from shapegrasp.correspond import correspond_many
from shapegrasp.datasets import load_shapes

data = Path(__file__).resolve().parents[2] / "shared" / "data" / "mpeg7"
if not data.is_dir():
    sys.exit(f"MPEG-7 not found at {data}; skipping")
contours, _ = load_shapes(data)
c = contours[::14]
t = time.perf_counter()
batch = correspond_many(c, c, chunk=4096)
dt = time.perf_counter() - t
print(f"{len(batch.cost)} pairs in {dt:.2f} s: {1e3 * dt / len(batch.cost):.3f} ms/pair")
