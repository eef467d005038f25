"""Print preparation against VTK and fast-simplification, on the same mesh, in one run.

The mesh: the CT phantom of benches/compare.py cut to 128 slices (512 x 512 x 128 int16,
0.7 x 0.7 x 1 mm) at 300 HU, about 2.2 M triangles, extracted once by mcube and written as
binary PLY. Then, median of --runs each:
  smoothing, 20 iterations: mcube's Taubin filter (the `prep_timing` example, in memory)
      against vtkWindowedSincPolyDataFilter (20 iterations, pass band 0.1);
  decimation to 10 %: mcube's collapse, alone and within a 0.1 mm budget, against
      vtkQuadricDecimation (target reduction 0.9) and fast_simplification.simplify (0.9).
Every output is measured the same way here: boundary and non-manifold edges, edges used
twice in one direction (misoriented), the Euler characteristic against the input's (a
change means the topology changed), and the distance from its vertices to the input surface
(vtkImplicitPolyDataDistance; at most 200 000 vertices, strided), mean and max.

Usage: .venv/bin/python benches/prep.py [--runs 3] [--out bench-out]
Needs fast-simplification (benches/requirements.txt). Prints a Markdown table;
docs/benchmarks.md records a run.
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))


def faces_of(mesh):
    return np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]


def topology(points, faces):
    """(boundary edges, non-manifold edges, misoriented edges, Euler characteristic)."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    n = len(points) + 1
    lo, hi = directed.min(axis=1), directed.max(axis=1)
    _, counts = np.unique(lo * n + hi, return_counts=True)
    _, dcounts = np.unique(directed[:, 0] * n + directed[:, 1], return_counts=True)
    used = len(np.unique(faces))
    return int((counts == 1).sum()), int((counts > 2).sum()), int((dcounts > 1).sum()), used - len(counts) + len(faces)


def deviation(reference, points):
    import vtk

    distance = vtk.vtkImplicitPolyDataDistance()
    distance.SetInput(reference)
    # At most 200 000 vertices, evenly strided.
    stride = max(1, len(points) // 200_000)
    d = np.abs(np.array([distance.EvaluateFunction(p) for p in points[::stride]]))
    return float(d.mean()), float(d.max())


def timed(runs, f):
    times, out = [], None
    for _ in range(runs):
        started = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - started)
    return statistics.median(times), out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "bench-out"))
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import compare

    raw = out / "ct128.raw"
    if not raw.exists():
        compare.ct_phantom(raw, nz=128)
    subprocess.run(["cargo", "build", "--release", "--quiet", "--example", "prep_timing"], cwd=ROOT, check=True)
    prefix = out / "ct128"
    line = subprocess.run([ROOT / "target/release/examples/prep_timing", raw, "512,512,128", "i16", "0.7,0.7,1.0",
                           "300", str(args.runs), prefix], check=True, capture_output=True, text=True).stdout
    ours = json.loads(line)

    import fast_simplification
    import pyvista as pv
    import vtk

    mesh = pv.read(f"{prefix}.mesh.ply")
    points = np.asarray(mesh.points)
    faces = faces_of(mesh)
    chi = topology(points, faces)[3]

    def smooth_vtk():
        f = vtk.vtkWindowedSincPolyDataFilter()
        f.SetInputData(mesh)
        f.SetNumberOfIterations(20)
        f.SetPassBand(0.1)
        f.BoundarySmoothingOff()
        f.FeatureEdgeSmoothingOff()
        f.NonManifoldSmoothingOn()
        f.NormalizeCoordinatesOn()
        f.Update()
        return pv.wrap(f.GetOutput())

    def quadric_vtk():
        f = vtk.vtkQuadricDecimation()
        f.SetInputData(mesh)
        f.SetTargetReduction(0.9)
        f.Update()
        return pv.wrap(f.GetOutput())

    def fast():
        p, f = fast_simplification.simplify(points.astype(np.float32), faces, 0.9)
        return pv.PolyData(p, np.hstack([np.full((len(f), 1), 3), f]).astype(np.int64))

    rows = []
    vtk_smooth_s, vtk_smoothed = timed(args.runs, smooth_vtk)
    vtk_dec_s, vtk_decimated = timed(args.runs, quadric_vtk)
    fast_s, fast_decimated = timed(args.runs, fast)
    outputs = [
        ("smooth 20", "mcube Taubin", ours["smooth_s"], pv.read(f"{prefix}.smooth.ply")),
        ("smooth 20", "vtkWindowedSinc", vtk_smooth_s, vtk_smoothed),
        ("decimate 10 %", "mcube", ours["decimate_s"], pv.read(f"{prefix}.decimate.ply")),
        ("decimate 10 %, 0.1 mm", "mcube", ours["budget_s"], pv.read(f"{prefix}.budget.ply")),
        ("decimate 10 %", "vtkQuadricDecimation", vtk_dec_s, vtk_decimated),
        ("decimate 10 %", "fast-simplification", fast_s, fast_decimated),
    ]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; vtk {vtk.vtkVersion.GetVTKVersion()}; "
          f"fast-simplification {fast_simplification.__version__ if hasattr(fast_simplification, '__version__') else '?'}; "
          f"runs {args.runs} (medians); input {ours['triangles']} triangles, Euler characteristic {chi}")
    print()
    print("| stage | tool | seconds | triangles | boundary edges | non-manifold edges | misoriented edges | Euler char. change | mean dev. mm | max dev. mm |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for stage, tool, seconds, result in outputs:
        p, f = np.asarray(result.points), faces_of(result)
        b, nm, mis, c = topology(p, f)
        mean, worst = deviation(mesh, p)
        print(f"| {stage} | {tool} | {seconds:.3f} | {len(f)} | {b} | {nm} | {mis} | {c - chi:+d} | {mean:.4f} | {worst:.4f} |")
        sys.stdout.flush()
    print()
    print(f"smoothing: mcube {vtk_smooth_s / ours['smooth_s']:.1f}x faster than vtkWindowedSincPolyDataFilter; "
          f"decimation: mcube {vtk_dec_s / ours['decimate_s']:.1f}x faster than vtkQuadricDecimation, "
          f"{fast_s / ours['decimate_s']:.2f}x fast-simplification's speed "
          f"(within 0.1 mm: {vtk_dec_s / ours['budget_s']:.1f}x and {fast_s / ours['budget_s']:.2f}x)")


if __name__ == "__main__":
    main()
