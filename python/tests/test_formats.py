"""Interchange with other tools through the command-line binary (target/release/scores, built by
`cargo build --release`; the tests fail when it is missing): a GLB written by trimesh from our
OBJ export imports with the same parts and boxes as the OBJ itself."""

import json
import subprocess
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[2]
BIN = REPO / "target" / "release" / "scores"


def run(*args):
    assert BIN.exists(), f"{BIN} is missing: run `cargo build --release` first"
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True)
    assert p.returncode == 0, f"scores {' '.join(map(str, args))} failed:\n{p.stderr}"
    return p.stdout


def box(center, lengths, angle=0.0):
    c, s = np.cos(angle), np.sin(angle)
    return {
        "obb": {
            "center": list(center),
            "lengths": list(lengths),
            "axis1": [c, s, 0.0],
            "axis2": [-s, c, 0.0],
        }
    }


def boxes_of(dataset):
    """Box centre, lengths and part of every part of the one shape in a dataset."""
    index = json.loads((dataset / "index.json").read_text())
    assert len(index["shapes"]) == 1
    shape = json.loads((dataset / index["shapes"][0]["file"]).read_text())
    return [(np.array(p["obb"]["center"]), np.array(p["obb"]["lengths"]), p) for p in shape["parts"]]


def test_trimesh_glb_of_our_obj_export_imports_like_the_obj(tmp_path):
    parts = [
        box([0, 0.5, 0], [1.0, 0.1, 1.0]),
        box([0, 1.0, -0.45], [1.0, 0.9, 0.1]),
        box([-0.45, 0.25, -0.45], [0.1, 0.5, 0.1]),
        box([0.45, 0.25, -0.45], [0.1, 0.5, 0.1]),
        box([-0.45, 0.25, 0.45], [0.1, 0.5, 0.1]),
        box([0.45, 0.25, 0.45], [0.1, 0.5, 0.1]),
        box([0.0, 1.6, 0.0], [0.6, 0.2, 0.3], angle=0.4),  # a turned box
    ]
    shape = {"format": "scores-shape", "version": 1, "id": "chair", "parts": parts}
    (tmp_path / "chair.json").write_text(json.dumps(shape))
    obj = tmp_path / "chair.obj"
    run("export", tmp_path / "chair.json", "-o", obj)

    scene = trimesh.load(obj, split_object=True, group_material=False, process=False, force="scene")
    assert len(scene.geometry) == len(parts), list(scene.geometry)
    glb = tmp_path / "trimesh.glb"
    scene.export(glb)

    run("import", "obj", obj, "-o", tmp_path / "from_obj")
    out = run("import", "glb", glb, "-o", tmp_path / "from_glb")
    assert "0 rebuilt exactly" in out, out
    from_obj = boxes_of(tmp_path / "from_obj")
    from_glb = boxes_of(tmp_path / "from_glb")
    assert len(from_glb) == len(from_obj) == len(parts)
    # trimesh renames the objects, so parts are matched by their box centres (well apart).
    sources = [(np.array(p["obb"]["center"]), np.array(p["obb"]["lengths"])) for p in parts]
    for reference in (from_obj, sources):
        matched = set()
        for c, l, part in from_glb:
            k = int(np.argmin([np.linalg.norm(c - r[0]) for r in reference]))
            matched.add(k)
            c0, l0 = reference[k][0], reference[k][1]
            assert np.allclose(c, c0, atol=1e-5), (c, c0)
            # Edge lengths match up to the order of the axes the fit picks.
            assert np.allclose(np.sort(l), np.sort(l0), atol=1e-5), (l, l0)
            assert part["mesh"].endswith(".obj")
        assert len(matched) == len(parts), "one part per source part"
