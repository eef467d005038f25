"""Writing meshes: mcube's writers against VTK's vtkSTLWriter and vtkPLYWriter, same mesh,
same machine, one run.

The mesh is the CT phantom of compare.py at 300 HU (about 7 M triangles). mcube's time is
the write stage of its JSON report (`--no-check`, so nothing runs beside the writer), for
binary STL, binary PLY and ASCII STL. VTK's is Write() on a vtkPolyData of the same mesh
(read once from mcube's PLY, untimed). All files go to /dev/shm when there is one, so the
disk adds nothing. Medians of --runs.

Usage: .venv/bin/python benches/writers.py [--runs 5] [--out bench-out]
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))
from compare import ct_phantom  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "bench-out"))
    args = parser.parse_args()
    import vtk

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    shm = pathlib.Path("/dev/shm") if os.path.isdir("/dev/shm") else out
    raw = out / "ct.raw"
    if not raw.exists():
        ct_phantom(raw)
    mcube = ROOT / "target" / "release" / "mcube"
    common = [str(raw), "--dims", "512,512,400", "--dtype", "i16", "--spacing", "0.7,0.7,1", "--iso", "300", "-q", "--no-check"]

    def mcube_write(name, extra):
        report = shm / "mcube-writers.json"
        subprocess.run([mcube, *common, *extra, "-o", str(shm / name), "--report", str(report)], check=True)
        doc = json.loads(report.read_text())
        seconds = next(s["seconds"] for s in doc["stages"] if s["name"] == "write")
        return seconds, doc["mesh"]["triangles"]

    _, triangles = mcube_write("mesh.ply", [])
    reader = vtk.vtkPLYReader()
    reader.SetFileName(str(shm / "mesh.ply"))
    reader.Update()
    poly = reader.GetOutput()

    def vtk_write(writer, name, ascii):
        writer.SetInputData(poly)
        writer.SetFileName(str(shm / name))
        if ascii:
            writer.SetFileTypeToASCII()
        else:
            writer.SetFileTypeToBinary()
        started = time.perf_counter()
        writer.Write()
        return time.perf_counter() - started

    cases = [
        ("binary STL", ["--format", "stl"], lambda: vtk_write(vtk.vtkSTLWriter(), "vtk.stl", False)),
        ("binary PLY", ["--format", "ply"], lambda: vtk_write(vtk.vtkPLYWriter(), "vtk.ply", False)),
        ("ASCII STL", ["--format", "stl", "--ascii"], lambda: vtk_write(vtk.vtkSTLWriter(), "vtk-ascii.stl", True)),
    ]
    rows = []
    for name, extra, vtk_case in cases:
        ours, theirs = [], []
        for _ in range(args.runs):
            ours.append(mcube_write("mcube-out", extra)[0])
            theirs.append(vtk_case())
        rows.append((name, statistics.median(ours), statistics.median(theirs)))
    for f in ["mesh.ply", "mcube-out", "vtk.stl", "vtk.ply", "vtk-ascii.stl", "mcube-writers.json"]:
        (shm / f).unlink(missing_ok=True)
    print(f"machine: {os.cpu_count()} cores; vtk {vtk.vtkVersion.GetVTKVersion()}; {triangles} triangles; runs {args.runs} (medians)\n")
    print("| format | mcube write s | VTK write s | VTK / mcube |")
    print("|---|---|---|---|")
    for name, ours, theirs in rows:
        print(f"| {name} | {ours:.3f} | {theirs:.3f} | {theirs / ours:.2f}x |")


if __name__ == "__main__":
    main()
