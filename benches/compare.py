"""mcube against VTK's vtkFlyingEdges3D, on the same machine, in one run.

Volumes (generated deterministically into --out on first use):
  ball     256^3 int16, radius 80 mm at 0.8 x 0.8 x 1.0 mm, tanh profile, iso 0
  ct       512 x 512 x 400 int16 CT-like phantom (air -1000, soft tissue ~40, bone shells
           700-1500 HU, thin plates and rods, Gaussian noise sigma 20), iso 300
  gyroid   256^3 float32 gyroid, iso 0 (many ambiguous cells)

Measures, median of --runs runs each:
  (a) extraction alone on data already in memory: mcube's `extract_timing` example against
      vtkFlyingEdges3D.Update() on a vtkImageData of the same samples;
  (b) the whole process, raw file to binary STL: the `mcube` command against
      benches/vtk_pipeline.py (numpy.fromfile -> vtkFlyingEdges3D -> vtkSTLWriter), both as
      fresh processes, with their peak resident memory;
  (c) with the ct volume: the whole process from the same phantom as a gzipped NIfTI file
      (bench-out/ct.nii.gz, level 6, one member) against benches/vtk_nifti_pipeline.py
      (vtkNIFTIImageReader -> vtkFlyingEdges3D -> vtkSTLWriter);
  (d) with --prep, the ct volume only: print preparation as the user runs it, the whole
      process `mcube RAW ... --smooth 20 --decimate 0.1` (with the deviation figures its
      report carries) against benches/vtk_prep_pipeline.py (vtkFlyingEdges3D ->
      vtkWindowedSincPolyDataFilter(20) -> vtkQuadricDecimation(0.9) -> vtkSTLWriter).
      About 17 s per mcube run and two minutes per VTK run; (a) to (c) are skipped.
      With --prep-volume ct-large: the same options on a 1024 x 1024 x 800 version of the
      phantom (0.5 x 0.5 x 0.7 mm, about 19 M triangles), mcube alone, time and peak memory.

With --callgrind, instead: instructions executed (valgrind's callgrind, one thread, no
timing noise) by the whole `mcube` process and, toggled on vtkFlyingEdges3D's RequestData,
by Flying Edges' kernel alone inside the VTK script; plus mcube's share by function group.

Usage: .venv/bin/python benches/compare.py [--runs 5] [--out bench-out] [--only ct]
       [--callgrind | --prep [--prep-volume ct-large]]
Prints a Markdown table; docs/benchmarks.md records one run. The budget column is the
memory target: the volume's size + 1.2 x the mesh (12 bytes per vertex and per triangle)
+ 64 MiB.
"""

import argparse
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent


def ball(path):
    n = 256
    sp = np.array([0.8, 0.8, 1.0])
    z, y, x = np.ogrid[0:n, 0:n, 0:n]
    r = np.sqrt((x * sp[0] - 102.3) ** 2 + (y * sp[1] - 101.7) ** 2 + (z * sp[2] - 128.4) ** 2)
    v = np.round(1000 * np.tanh((80.0 - r) / 2.0)).astype("<i2")
    v.tofile(path)
    return dict(dims=(n, n, n), dtype="i16", spacing=tuple(sp), iso=0.0)


def ct_phantom(path, nx=512, ny=512, nz=400, sp=(0.7, 0.7, 1.0)):
    rng = np.random.default_rng(20261212)
    y, x = np.mgrid[0:ny, 0:nx].astype(np.float32)
    px, py = (x - (nx - 1) / 2) * sp[0], (y - (ny - 1) / 2) * sp[1]
    with open(path, "wb") as out:
        for k in range(nz):
            pz = (k - (nz - 1) / 2) * sp[2]
            s = np.full((ny, nx), -1000.0, dtype=np.float32)
            body = (px / 160.0) ** 2 + (py / 120.0) ** 2 < 1.0
            s[body] = 40.0
            # Pelvis-like shell: an elliptic ring of cortical bone around marrow.
            ring = np.sqrt((px / 110.0) ** 2 + ((py - 10) / 80.0) ** 2)
            s[(ring > 0.86) & (ring < 0.93)] = 1200.0 + 300.0 * np.sin(pz / 17.0)
            # Spine: a column of vertebrae (bone shells with a softer core) and discs.
            d = np.hypot(px, py - 70.0)
            vertebra = (pz % 30.0) < 24.0
            if vertebra:
                s[(d < 18.0) & (d > 14.5)] = 1400.0
                s[d <= 14.5] = 250.0
            # Ribs: thin oblique bands, two to three voxels thick.
            for j in range(6):
                a = (px * np.cos(0.3 * j) + py * np.sin(0.3 * j)) / 130.0
                rib = np.abs(np.hypot(px / 150.0, py / 112.0) - 0.95 + 0.02 * j) < 0.012
                s[rib & (np.abs(((pz + 40 * a) % 45.0) - 22.0) < 6.0)] = 700.0 + 100.0 * j
            # Thin structures: plates one voxel thick and rods of 1.5 mm.
            plates = (np.abs(((px + pz) % 23.0) - 11.5) < 0.5) & (np.abs(px) < 60) & (np.abs(py + 40) < 30)
            s[plates] = 800.0
            rods = np.hypot(((px - 40) % 9.0) - 4.5, ((py + 20 + pz * 0.3) % 9.0) - 4.5) < 0.75
            s[rods & (np.abs(px - 40) < 30) & (np.abs(py + 20) < 30)] = 900.0
            s += rng.normal(0.0, 20.0, s.shape).astype(np.float32)
            np.clip(np.round(s), -1024, 3071).astype("<i2").tofile(out)
    return dict(dims=(nx, ny, nz), dtype="i16", spacing=sp, iso=300.0)


def gyroid(path):
    n = 256
    t = np.arange(n, dtype=np.float32) * (2 * np.pi / 32.0)
    z, y, x = t[:, None, None], t[None, :, None], t[None, None, :]
    v = (np.sin(x) * np.cos(y) + np.sin(y) * np.cos(z) + np.sin(z) * np.cos(x)).astype("<f4")
    v.tofile(path)
    return dict(dims=(n, n, n), dtype="f32", spacing=(0.5, 0.5, 0.5), iso=0.0)


def ct_large(path):
    """The ct phantom's body sampled finer and longer: 1024 x 1024 x 800 at 0.5 x 0.5 x 0.7 mm
    (1.6 GiB of int16), for print preparation at scale (about 19 M triangles at 300 HU)."""
    return ct_phantom(path, nx=1024, ny=1024, nz=800, sp=(0.5, 0.5, 0.7))


VOLUMES = {"ball": ball, "ct": ct_phantom, "gyroid": gyroid}
# Only for --prep --prep-volume ct-large (not in the default runs: 1.6 GiB).
LARGE = {"ct-large": ct_large}


def nifti_gz(out, name):
    """The volume `name` as a gzipped NIfTI-1 file (int16 or float32, spacing in pixdim and
    an sform scaling the axes, one gzip member at level 6, as nibabel and most tools write),
    generated from its raw file on first use; returns the path and the spec."""
    import gzip
    import struct

    raw, spec = volume(out, name)
    path = out / f"{name}.nii.gz"
    if path.exists():
        return path, spec
    datatype, bitpix = {"i16": (4, 16), "f32": (16, 32), "u8": (2, 8), "u16": (512, 16)}[spec["dtype"]]
    header = bytearray(352)
    struct.pack_into("<i", header, 0, 348)
    struct.pack_into("<8h", header, 40, 3, *spec["dims"], 1, 1, 1, 1)
    struct.pack_into("<hh", header, 70, datatype, bitpix)
    struct.pack_into("<8f", header, 76, 1.0, *spec["spacing"], 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<f", header, 108, 352.0)
    header[123] = 2  # millimetres
    struct.pack_into("<hh", header, 252, 0, 1)  # qform_code 0, sform_code 1 (scanner)
    sx, sy, sz = spec["spacing"]
    struct.pack_into("<12f", header, 280, sx, 0, 0, 0, 0, sy, 0, 0, 0, 0, sz, 0)
    header[344:348] = b"n+1\0"
    partial = path.with_suffix(".part")
    with gzip.open(partial, "wb", compresslevel=6) as f:
        f.write(bytes(header))
        with open(raw, "rb") as r:
            while block := r.read(1 << 24):
                f.write(block)
    partial.rename(path)
    return path, spec
NUMPY_TYPE = {"i16": "<i2", "f32": "<f4", "u8": "u1", "u16": "<u2"}


def run_measured(cmd):
    """Runs cmd; returns (wall seconds, peak RSS in MiB, stdout and stderr).

    Linux charges a child's peak RSS with its parent's memory up to exec (the kernel keeps
    the pre-exec high-water mark), so this big Python process cannot measure its children
    directly. GNU time (/usr/bin/time, a small process) starts the command instead."""
    import tempfile

    cmd = [str(c) for c in cmd]
    with tempfile.NamedTemporaryFile("r") as rss, tempfile.TemporaryFile() as out:
        started = time.perf_counter()
        done = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", rss.name, *cmd], stdout=out, stderr=subprocess.STDOUT)
        wall = time.perf_counter() - started
        out.seek(0)
        text = out.read().decode()
        peak_kib = int(open(rss.name).read().split()[-1])
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{text}")
    return wall, peak_kib / 1024.0, text


def callgrind(cmd, *extra):
    """Instructions executed by cmd under callgrind, and the profile file (for callgrind_annotate)."""
    import tempfile

    profile = tempfile.NamedTemporaryFile(prefix="callgrind.", suffix=".out", delete=False).name
    done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={profile}", *extra,
                           *[str(c) for c in cmd]], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"callgrind of {cmd} failed:\n{done.stderr[-2000:]}")
    for line in done.stderr.splitlines():
        if "Collected :" in line:
            return int(line.split()[-1]), profile
    raise RuntimeError(f"no callgrind total in:\n{done.stderr[-2000:]}")


def callgrind_groups(profile):
    """mcube's instructions by module (each function's own cost, with what was inlined into
    it; closures run by rayon or std are counted under their source file), largest first."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=no", "--auto=no", "--threshold=100", profile],
                          capture_output=True, text=True, check=True).stdout
    groups, table = {}, False
    for line in text.splitlines():
        if line.strip().endswith("file:function"):
            table = True
            continue
        parts = line.strip().split(None, 2)
        if not table or len(parts) < 3 or not parts[0].replace(",", "").isdigit():
            continue
        count = int(parts[0].replace(",", ""))
        where = parts[2].split(" [", 1)[0]
        source, _, function = where.partition(":")
        if "mcube::" in function:
            key = "::".join(function.split("mcube::", 1)[1].split("::")[:2])
        elif "/src/" in source and "/.cargo/" not in source and "/rustc/" not in source or source.startswith("src/"):
            key = "src/" + source.rsplit("src/", 1)[1]
        elif "memcpy" in function or "memset" in function or "memmove" in function:
            key = "memcpy/memset"
        else:
            key = "other (libc, rayon, std)"
        groups[key] = groups.get(key, 0) + count
    return sorted(groups.items(), key=lambda kv: -kv[1])


def instruction_counts(args, out, mcube):
    print("| volume | mcube whole process G instr | VTK FE kernel G instr | mcube / (2/3 FE) |")
    print("|---|---|---|---|")
    for name in args.only or ["ct"]:
        raw, spec = volume(out, name)
        dims = ",".join(map(str, spec["dims"]))
        spacing = ",".join(map(str, spec["spacing"]))
        iso = str(spec["iso"])
        ours, profile = callgrind([mcube, raw, "--dims", dims, "--dtype", spec["dtype"], "--spacing", spacing,
                                   "--iso", iso, "--threads", "1", "-q", "-o", f"/dev/shm/{name}.cg.stl"])
        theirs, vtk_profile = callgrind([sys.executable, ROOT / "benches/vtk_pipeline.py", raw, dims, spec["dtype"],
                                         spacing, iso, f"/dev/shm/{name}.cgvtk.stl"],
                                        "--toggle-collect=*vtkFlyingEdges3D*RequestData*")
        print(f"| {name} | {ours / 1e9:.3f} | {theirs / 1e9:.3f} | {ours / (theirs * 2 / 3):.2f} |")
        for k, v in callgrind_groups(profile)[:16]:
            print(f"| - {k} | {v / 1e9:.3f} | | |")
        for f in pathlib.Path("/dev/shm").glob(f"{name}.cg*.stl"):
            f.unlink()
        os.unlink(vtk_profile)
        os.unlink(profile)
        sys.stdout.flush()


def volume(out, name):
    raw = out / f"{name}.raw"
    spec_file = out / f"{name}.spec"
    if not raw.exists() or not spec_file.exists():
        spec = {**VOLUMES, **LARGE}[name](raw)
        spec_file.write_text(repr(spec))
    return raw, eval(spec_file.read_text())


def vtk_extract_times(raw, spec, runs):
    import vtk
    from vtk.util import numpy_support

    data = np.fromfile(raw, dtype=NUMPY_TYPE[spec["dtype"]])
    image = vtk.vtkImageData()
    image.SetDimensions(*spec["dims"])
    image.SetSpacing(*spec["spacing"])
    array = numpy_support.numpy_to_vtk(data, deep=False)
    image.GetPointData().SetScalars(array)
    times, triangles = [], 0
    for _ in range(runs):
        fe = vtk.vtkFlyingEdges3D()
        fe.SetInputData(image)
        fe.SetValue(0, spec["iso"])
        fe.ComputeNormalsOff()
        fe.ComputeGradientsOff()
        fe.ComputeScalarsOff()
        started = time.perf_counter()
        fe.Update()
        times.append(time.perf_counter() - started)
        triangles = fe.GetOutput().GetNumberOfPolys()
    return times, triangles


def print_prep(args, out, mcube, stl_dir):
    """(d): `--smooth 20 --decimate 0.1` on the ct phantom, whole process, against VTK; on
    ct-large, mcube alone (its targets are absolute: time and peak memory)."""
    import vtk

    name = args.prep_volume
    raw, spec = volume(out, name)
    dims = ",".join(map(str, spec["dims"]))
    spacing = ",".join(map(str, spec["spacing"]))
    iso = str(spec["iso"])
    with_vtk = name == "ct"
    ours, theirs, peak_ours, peak_theirs = [], [], [], []
    for _ in range(args.runs):
        w, m, _ = run_measured([mcube, raw, "--dims", dims, "--dtype", spec["dtype"], "--spacing", spacing,
                                "--iso", iso, "--smooth", "20", "--decimate", "0.1", "-q",
                                "-o", stl_dir / "prep.mcube.stl"])
        ours.append(w)
        peak_ours.append(m)
        if with_vtk:
            w, m, _ = run_measured([sys.executable, ROOT / "benches/vtk_prep_pipeline.py", raw, dims,
                                    spec["dtype"], spacing, iso, stl_dir / "prep.vtk.stl"])
            theirs.append(w)
            peak_theirs.append(m)
    who = ("mcube", "vtk") if with_vtk else ("mcube",)
    triangles = [((stl_dir / f"prep.{w}.stl").stat().st_size - 84) // 50 for w in who]
    for f in stl_dir.glob("prep.*.stl"):
        f.unlink()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; vtk {vtk.vtkVersion.GetVTKVersion()}; runs {args.runs} (medians)")
    print()
    wo = statistics.median(ours)
    if with_vtk:
        wt = statistics.median(theirs)
        print("| work | triangles out mcube / VTK | whole mcube s | whole VTK s | ratio | peak MiB mcube | peak MiB VTK |")
        print("|---|---|---|---|---|---|---|")
        print(f"| {name}, --smooth 20 --decimate 0.1 | {triangles[0]} / {triangles[1]} | {wo:.2f} | {wt:.2f} "
              f"| {wt / wo:.2f}x | {max(peak_ours):.0f} | {max(peak_theirs):.0f} |")
    else:
        print("| work | triangles out | whole mcube s (runs) | peak MiB mcube (runs) |")
        print("|---|---|---|---|")
        print(f"| {name}, --smooth 20 --decimate 0.1 | {triangles[0]} | {wo:.2f} ({', '.join(f'{w:.2f}' for w in ours)}) "
              f"| {max(peak_ours):.0f} ({', '.join(f'{m:.0f}' for m in peak_ours)}) |")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "bench-out"))
    parser.add_argument("--only", choices=sorted(VOLUMES), action="append")
    parser.add_argument("--callgrind", action="store_true",
                        help="count instructions (one thread) instead of timing; the ct volume unless --only")
    parser.add_argument("--prep", action="store_true",
                        help="print preparation (--smooth 20 --decimate 0.1), whole process, against VTK; the ct volume")
    parser.add_argument("--prep-volume", choices=["ct", "ct-large"], default="ct",
                        help="with --prep: ct (against VTK) or ct-large (1024 x 1024 x 800, mcube alone)")
    parser.add_argument("--stl-dir", default="/dev/shm" if os.path.isdir("/dev/shm") else None,
                        help="where the STL files go (default /dev/shm: in memory, so disk writeback does not add noise)")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stl_dir = pathlib.Path(args.stl_dir or args.out)
    if not os.path.exists("/usr/bin/time"):
        sys.exit("benches/compare.py needs GNU time (/usr/bin/time; Debian package 'time') to measure peak memory")
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "mcube", "--example", "extract_timing"], cwd=ROOT, check=True)
    mcube = ROOT / "target/release/mcube"
    timing = ROOT / "target/release/examples/extract_timing"

    if args.callgrind:
        import shutil

        if not shutil.which("valgrind") or not shutil.which("callgrind_annotate"):
            sys.exit("benches/compare.py --callgrind needs valgrind (Debian package 'valgrind')")
        instruction_counts(args, out, mcube)
        return
    if args.prep:
        print_prep(args, out, mcube, stl_dir)
        return
    import vtk

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; vtk {vtk.vtkVersion.GetVTKVersion()}; runs {args.runs} (medians)")
    print()
    print("| volume | triangles mcube / VTK | extract mcube s | extract VTK s | ratio | whole mcube s | whole VTK s | ratio | peak MiB mcube | peak MiB VTK | budget MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.only or sorted(VOLUMES):
        raw, spec = volume(out, name)
        dims = ",".join(map(str, spec["dims"]))
        spacing = ",".join(map(str, spec["spacing"]))
        iso = str(spec["iso"])
        _, _, line = run_measured([timing, raw, dims, spec["dtype"], spacing, iso, str(args.runs)])
        fields = line.split()
        ours = float(fields[1])
        our_triangles = int(fields[fields.index("triangles") + 1])
        our_vertices = int(fields[fields.index("vertices") + 1])
        vtk_times, vtk_triangles = vtk_extract_times(raw, spec, args.runs)
        theirs = statistics.median(vtk_times)

        whole_ours, whole_theirs, peak_ours, peak_theirs = [], [], [], []
        for _ in range(args.runs):
            w, m, _ = run_measured([mcube, raw, "--dims", dims, "--dtype", spec["dtype"], "--spacing", spacing,
                                    "--iso", iso, "-q", "-o", stl_dir / f"{name}.mcube.stl"])
            whole_ours.append(w)
            peak_ours.append(m)
            w, m, _ = run_measured([sys.executable, ROOT / "benches/vtk_pipeline.py", raw, dims, spec["dtype"], spacing,
                                    iso, stl_dir / f"{name}.vtk.stl"])
            whole_theirs.append(w)
            peak_theirs.append(m)
        wo, wt = statistics.median(whole_ours), statistics.median(whole_theirs)
        size = raw.stat().st_size / 2**20
        budget = size + 1.2 * 12 * (our_vertices + our_triangles) / 2**20 + 64
        for f in stl_dir.glob(f"{name}.*.stl"):
            f.unlink()
        print(f"| {name} | {our_triangles} / {vtk_triangles} | {ours:.3f} | {theirs:.3f} | {theirs / ours:.2f}x "
              f"| {wo:.3f} | {wt:.3f} | {wt / wo:.2f}x | {max(peak_ours):.0f} | {max(peak_theirs):.0f} | {budget:.0f} |")
        sys.stdout.flush()

    if "ct" in (args.only or sorted(VOLUMES)):
        # (c) the same CT phantom as a gzipped NIfTI file, whole process against VTK's reader.
        path, spec = nifti_gz(out, "ct")
        iso = str(spec["iso"])
        whole_ours, whole_theirs, peak_ours, peak_theirs = [], [], [], []
        for _ in range(args.runs):
            w, m, _ = run_measured([mcube, path, "--iso", iso, "-q", "-o", stl_dir / "ctgz.mcube.stl"])
            whole_ours.append(w)
            peak_ours.append(m)
            w, m, _ = run_measured([sys.executable, ROOT / "benches/vtk_nifti_pipeline.py", path, iso,
                                    stl_dir / "ctgz.vtk.stl"])
            whole_theirs.append(w)
            peak_theirs.append(m)
        for f in stl_dir.glob("ctgz.*.stl"):
            f.unlink()
        wo, wt = statistics.median(whole_ours), statistics.median(whole_theirs)
        print()
        print("| input | whole mcube s | whole VTK s (vtkNIFTIImageReader) | ratio | peak MiB mcube | peak MiB VTK |")
        print("|---|---|---|---|---|---|")
        print(f"| ct.nii.gz ({path.stat().st_size / 2**20:.0f} MiB) | {wo:.3f} | {wt:.3f} | {wt / wo:.2f}x "
              f"| {max(peak_ours):.0f} | {max(peak_theirs):.0f} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
