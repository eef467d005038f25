"""Touching labels after print preparation: how far one label's mesh goes into another's.

Runs the whole command, `mcube INPUT --labels STAGES -o DIR -q --report DIR/r.json`, with
each binary given (e.g. a build before joint smoothing and decimation, and the current
one), reads every label's STL back with pyvista and, for every ordered pair of labels,
counts the vertices of the first that the second does not share (bit for bit) and that lie
strictly inside the second's closed surface (vtkSelectEnclosedPoints), and how deep the
deepest is (vtkImplicitPolyDataDistance), and how many are deeper than 0.001 mm (the others
lie on the other label's surface, to f32 rounding, where two labels touch in one plane with
different triangles). Also prints the run's time, its triangles, the
extracted ones, and the report's `joint` field.

Usage: .venv/bin/python benches/label_contact.py --mcube target/release/mcube [--mcube OLD]
           [--input ../shared/testdata/slicerio/Segmentation.seg.nrrd] -- --smooth 20 --decimate 0.25
docs/benchmarks.md ("Joint smoothing and decimation of labels") records a run.
"""

import argparse
import json
import pathlib
import subprocess
import tempfile
import time
import warnings

import numpy as np
import pyvista as pv

ROOT = pathlib.Path(__file__).resolve().parent.parent


def inside_points(points, surface):
    cloud = pv.PolyData(points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chosen = cloud.select_enclosed_points(surface, tolerance=1e-9, check_surface=False)
    return chosen["SelectedPoints"].astype(bool)


def contact(folder):
    meshes = {p.stem: pv.read(p) for p in sorted(folder.glob("*.stl"))}
    count, deep, deepest = 0, 0, 0.0
    for a, ma in meshes.items():
        pa = np.asarray(ma.points)
        for b, mb in meshes.items():
            if a == b:
                continue
            shared = {tuple(q) for q in np.asarray(mb.points)}
            lo, hi = np.asarray(mb.bounds[::2]), np.asarray(mb.bounds[1::2])
            own = np.array([tuple(p) not in shared for p in pa]) & np.all((pa > lo) & (pa < hi), axis=1)
            if not own.any():
                continue
            inside = inside_points(pa[own], mb)
            if inside.any():
                depth = pv.PolyData(pa[own][inside]).compute_implicit_distance(mb)["implicit_distance"]
                count += int(inside.sum())
                deep += int((np.abs(depth) > 1e-3).sum())
                deepest = max(deepest, float(np.abs(depth).max()))
    return count, deep, deepest


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mcube", action="append", required=True, help="an mcube binary (repeat to compare)")
    parser.add_argument("--input", default=str(ROOT.parent / "shared/testdata/slicerio/Segmentation.seg.nrrd"))
    parser.add_argument("stages", nargs="*", help="the print-preparation options, after --")
    args = parser.parse_args()
    print(f"input {args.input}, stages {' '.join(args.stages) or '(none)'}")
    print("| binary | seconds | triangles (extracted) | vertices inside another label (deeper than 0.001 mm) "
          "| deepest, mm | joint |")
    print("|---|---|---|---|---|---|")
    for binary in args.mcube:
        with tempfile.TemporaryDirectory() as tmp:
            out = pathlib.Path(tmp) / "labels"
            command = [binary, args.input, "--labels", *args.stages, "-o", str(out), "-q",
                       "--report", str(pathlib.Path(tmp) / "r.json")]
            started = time.perf_counter()
            subprocess.run(command, check=True)
            seconds = time.perf_counter() - started
            report = json.loads((pathlib.Path(tmp) / "r.json").read_text())
            triangles = sum(label["triangles"] for label in report["labels"])
            extracted = sum(label["extracted"]["triangles"] for label in report["labels"])
            count, deep, deepest = contact(out)
            print(f"| {binary} | {seconds:.2f} | {triangles} ({extracted}) | {count} ({deep}) | {deepest:.2g} | "
                  f"{json.dumps(report.get('joint'))} |")


if __name__ == "__main__":
    main()
