"""Label maps: mcube --labels against VTK on the same map, in one run.

The map: 512 x 512 x 400 uint8, 0.8 x 0.8 x 1 mm, 100 labels, generated here with a fixed
seed: label 1 is a large ellipsoid (a body, whose box is most of the volume) and labels 2 to
100 are ellipsoids of random size (radii 8 to 40 voxels) and orientation placed inside it,
later ones over earlier ones, so many labels touch. Median of --runs each:
  mcube: `mcube map.raw ... --labels -o DIR -q`, the whole command: reading the file,
      finding the labels, meshing, checking and writing 100 binary STL files;
  vtkDiscreteFlyingEdges3D with the 100 label values (ComputeNormals and ComputeGradients
      off, ComputeScalars on), on the map already in memory, nothing written;
  pyvista's contour_labels (vtkSurfaceNets3D, smoothing off, boundary_style 'all'), the
      same; reported for reference: Surface Nets is another algorithm (one quad per voxel
      face pair, not an isosurface).
The issue's target is mcube at least 5x faster than vtkDiscreteFlyingEdges3D.

Usage: .venv/bin/python benches/labels.py [--runs 3] [--out bench-out]
Prints a Markdown table; docs/benchmarks.md records a run.
"""

import argparse
import pathlib
import platform
import shutil
import statistics
import subprocess
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
DIMS = (512, 512, 400)  # x, y, z
SPACING = (0.8, 0.8, 1.0)


def label_map(seed=6):
    """The map as a (z, y, x) uint8 array (x fastest in memory)."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = DIMS
    v = np.zeros((nz, ny, nx), np.uint8)

    def ellipsoid(label, centre, radii, rotation):
        lo = [max(0, int(c - r) - 1) for c, r in zip(centre, [max(radii)] * 3)]
        hi = [min(n, int(c + r) + 2) for c, r, n in zip(centre, [max(radii)] * 3, (nx, ny, nz))]
        z, y, x = np.mgrid[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]].astype(np.float32)
        d = np.stack([x - centre[0], y - centre[1], z - centre[2]], axis=-1) @ rotation
        inside = ((d / np.asarray(radii, np.float32)) ** 2).sum(axis=-1) <= 1.0
        v[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]][inside] = label

    ellipsoid(1, (256, 256, 200), (230, 180, 190), np.eye(3, dtype=np.float32))
    for label in range(2, 101):
        radii = rng.uniform(8, 40, size=3)
        # A random rotation (QR of a Gaussian matrix).
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        while True:
            centre = rng.uniform([60, 90, 60], [452, 422, 340])
            p = (centre - np.array([256, 256, 200])) / np.array([230, 180, 190])
            if (p ** 2).sum() < 0.6:
                break
        ellipsoid(label, centre, radii, q.astype(np.float32))
    return v


def median_time(runs, fn):
    times = []
    result = None
    for _ in range(runs):
        started = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - started)
    return statistics.median(times), times, result


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", default="bench-out")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(exist_ok=True)
    binary = ROOT / "target" / "release" / "mcube"

    started = time.perf_counter()
    volume = label_map()
    raw = out / "labels.raw"
    raw.write_bytes(volume.tobytes())
    present = np.unique(volume)
    present = present[present != 0]
    print(f"map: {DIMS[0]}x{DIMS[1]}x{DIMS[2]} uint8, {len(present)} labels, made in {time.perf_counter() - started:.1f} s")

    folder = out / "labels"

    def run_mcube():
        shutil.rmtree(folder, ignore_errors=True)
        dims = ",".join(map(str, DIMS))
        spacing = ",".join(map(str, SPACING))
        cmd = [str(binary), str(raw), "--dims", dims, "--dtype", "u8", "--spacing", spacing, "--labels", "-o", str(folder), "-q"]
        subprocess.run(cmd, check=True)
        return len(list(folder.iterdir()))

    t_mcube, all_mcube, files = median_time(args.runs, run_mcube)
    assert files == len(present), f"mcube wrote {files} files for {len(present)} labels"
    report = out / "labels.json"
    dims = ",".join(map(str, DIMS))
    spacing = ",".join(map(str, SPACING))
    subprocess.run([str(binary), str(raw), "--dims", dims, "--dtype", "u8", "--spacing", spacing, "--labels", "-o", str(folder), "-q", "--report", str(report)], check=True)
    import json

    doc = json.loads(report.read_text())
    mcube_triangles = sum(l["triangles"] for l in doc["labels"])
    closed = all(l["checks"]["closed"] and l["checks"]["manifold"] for l in doc["labels"])

    import pyvista as pv
    import vtk
    from vtk.util import numpy_support

    image = pv.ImageData(dimensions=DIMS, spacing=SPACING)
    image.point_data["labels"] = volume.ravel(order="C")
    image.set_active_scalars("labels")

    def run_vtk():
        f = vtk.vtkDiscreteFlyingEdges3D()
        f.SetInputData(image)
        f.ComputeNormalsOff()
        f.ComputeGradientsOff()
        f.ComputeScalarsOn()
        f.SetNumberOfContours(len(present))
        for i, label in enumerate(present):
            f.SetValue(i, float(label))
        f.Update()
        return f.GetOutput().GetNumberOfCells()

    t_vtk, all_vtk, vtk_triangles = median_time(args.runs, run_vtk)

    def run_nets():
        mesh = image.contour_labels("all", smoothing=False, output_mesh_type="triangles")
        return mesh.n_cells

    t_nets, all_nets, nets_triangles = median_time(args.runs, run_nets)

    cpu = platform.processor() or platform.machine()
    print(f"machine: {cpu}, {__import__('os').cpu_count()} cores; VTK {vtk.vtkVersion.GetVTKVersion()}, pyvista {pv.__version__}")
    print()
    print("| | seconds (median) | runs | triangles | mcube faster by |")
    print("|---|---|---|---|---|")
    fmt = lambda ts: " / ".join(f"{t:.2f}" for t in ts)
    print(f"| mcube --labels (read, mesh, check, write {files} STL) | {t_mcube:.2f} | {fmt(all_mcube)} | {mcube_triangles} | |")
    print(f"| vtkDiscreteFlyingEdges3D (in memory, nothing written) | {t_vtk:.2f} | {fmt(all_vtk)} | {vtk_triangles} | {t_vtk / t_mcube:.1f}x |")
    print(f"| pyvista contour_labels, Surface Nets (in memory) | {t_nets:.2f} | {fmt(all_nets)} | {nets_triangles} | {t_nets / t_mcube:.1f}x |")
    print()
    print(f"mcube meshes closed and manifold: {closed}; mcube's own split: load {doc['seconds']['load']:.2f} s, scan {doc['seconds']['scan']:.2f} s, mesh {doc['seconds']['mesh']:.2f} s")


if __name__ == "__main__":
    main()
