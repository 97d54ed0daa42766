"""Compose the upper parts of one GRASS chair with the legs of another, from Python.

    python python/examples/compose_two_chairs.py [GRASS_DATASET_FOLDER] [OUT_FOLDER]

The dataset folder is what `scores import grass ../shared/data/grass-chairs -o FOLDER` (or
`scores.import_dataset("grass", ...)`) writes; without one the script imports the shared GRASS
chairs into a temporary folder first.
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import scores


def main():
    if len(sys.argv) > 1:
        data = Path(sys.argv[1])
    else:
        data = Path(tempfile.mkdtemp()) / "grass"
        shared = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "grass-chairs"
        print(f"importing {shared} ...")
        scores.import_dataset("grass", shared, data)
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else Path(tempfile.mkdtemp()) / "merge"

    model = scores.Model.load("chair")  # the shipped model; load once, compose often
    shapes = scores.load_dataset(data, split="test")
    a, b = shapes[0], shapes[1]
    ya, yb = a.boxes()[:, 1], b.boxes()[:, 1]
    upper = [i for i in range(len(a)) if ya[i] >= np.median(ya)]
    lower = [i for i in range(len(b)) if yb[i] < np.median(yb)]

    result = scores.compose(model, [(a, upper), (b, lower)])
    print(result)
    for change in result.changes:
        print("  ", change)
    card = scores.scorecard(result.shape)
    print(f"floating boxes {card['floating_boxes']}, stands {card['stands']}")

    out.mkdir(parents=True, exist_ok=True)
    result.shape.save(out / "composed.json")
    result.shape.export(out / "composed.glb")
    picture = np.concatenate([result.input.render(300, 300), result.shape.render(300, 300)], axis=1)
    np.save(out / "before_after.npy", picture)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
