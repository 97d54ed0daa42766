"""The cost of calling composition from Python: import + model load, one compose, N composes.

    python python/examples/bench_calls.py GRASS_DATASET_FOLDER [N]

Composes the seat and back of grass-0010 with three lower parts of grass-0300 (20 iterations)
N times (default 1000) with one loaded model, and prints the time per call next to the time
spent inside Rust (`Composition.seconds`).
"""

import sys
import time
from pathlib import Path

t0 = time.perf_counter()
import scores  # noqa: E402

if len(sys.argv) < 2:
    sys.exit(__doc__)
data = Path(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
model = scores.Model.load("chair")
a = scores.Shape.load(data / "shapes" / "grass-0010.json")
b = scores.Shape.load(data / "shapes" / "grass-0300.json")
t1 = time.perf_counter()
scores.compose(model, [(a, [0, 1]), (b, [2, 3, 4])])
t2 = time.perf_counter()
inside = 0.0
for i in range(n):
    r = scores.compose(model, [(a, [0, 1]), (b, [2, 3, 4])], seed=i)
    inside += r.seconds
t3 = time.perf_counter()
print(
    f"import + model load {1000 * (t1 - t0):.1f} ms; first compose {1000 * (t2 - t1):.1f} ms; "
    f"{n} composes {t3 - t2:.2f} s = {1000 * (t3 - t2) / n:.2f} ms each "
    f"({1000 * inside / n:.2f} ms inside Rust)"
)
