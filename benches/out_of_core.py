"""Volumes larger than memory (issue 18): `mcube --stream` against reading the file, and
against the in-memory run where it fits, at several sizes of one generated field.

The field (uint16, n^3 samples at 0.1 mm, written slab by slab so generating it needs
little memory): a trabecular-like network inside a cylinder (the band |f| < 0.3 of a
smooth random field f, a sum of 8 plane waves of period n/8 samples with fixed random
directions and phases), plus a large smooth ellipsoid beside it; bone 2000, background
1000, a tanh edge one sample wide. Iso 1500. The same field in normalised coordinates at
every size, so time and memory can be compared across sizes.

For each size (default 512 and 1024; 2048 writes a 16 GiB file):
  read     `cat FILE > /dev/null` after dropping the page cache (root only; otherwise the
           file may be cached and the figure is the cache's), seconds and MB/s;
  stream   `mcube FILE --dims ... --stream --max-memory LIMIT -q -o OUT` as a fresh
           process under GNU time: seconds, peak resident memory, with a cold cache too;
  memory   the same without --stream or the limit, when the volume fits (--no-memory to
           skip), and whether both files are byte-identical (cmp);
  estimate `mcube FILE ... --estimate --max-memory LIMIT --report R` (warm): its seconds and
           peak, and the peaks it predicts for the streamed and the in-memory run beside
           the ones measured above (a second table).

With --input, the same field in another container, written once beside the raw file:
  raw      the raw file (default);
  nii.gz   a gzipped NIfTI-1 file (gzip -1), read in order, inflated as the windows ask;
  tiff     a folder of n uncompressed 16-bit TIFF slices, decoded window by window.
"read" is then the container's bytes (the .nii.gz's compressed bytes; the slice files).

With --args "OPTIONS", every mcube run gets these options too (component selection,
print preparation).

Usage: .venv/bin/python benches/out_of_core.py [--sizes 512,1024] [--limit 2G]
       [--input raw|nii.gz|tiff] [--out bench-out] [--mcube target/release/mcube]
       [--no-memory] [--no-estimate] [--args "OPTIONS"]
Prints a Markdown table; docs/benchmarks.md records a run.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent


def generate(path, n):
    """Writes the field at n^3 to path, slab by slab (a few n^2 arrays of memory)."""
    rng = np.random.default_rng(18)
    waves = 8
    directions = rng.normal(size=(waves, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    phases = rng.uniform(0, 2 * np.pi, size=waves)
    k = 2 * np.pi / (n / 8.0)
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    # cos(a + b) = cos a cos b - sin a sin b: the in-plane part once, the z part per plane.
    a = [k * (d[0] * x + d[1] * y) + p for d, p in zip(directions, phases)]
    cos_a = [np.cos(v).astype(np.float32) for v in a]
    sin_a = [np.sin(v).astype(np.float32) for v in a]
    del a
    # A cylinder along z at (0.35 n, 0.5 n), radius 0.3 n, holds the network; an
    # ellipsoid at (0.78 n, 0.5 n, 0.5 n), semi-axes 0.15 n, 0.3 n, 0.4 n, beside it.
    in_cylinder = np.hypot(x - 0.35 * n, y - 0.5 * n) < 0.3 * n
    ex, ey = ((x - 0.78 * n) / (0.15 * n)) ** 2, ((y - 0.5 * n) / (0.3 * n)) ** 2
    scale = np.float32(1.0 / k)  # |grad f| is about k: (0.3 - |f|) / k is about a distance in samples
    with open(path, "wb") as out:
        for z in range(n):
            f = np.zeros((n, n), np.float32)
            for j, d in enumerate(directions):
                b = k * d[2] * z
                f += cos_a[j] * np.float32(np.cos(b)) - sin_a[j] * np.float32(np.sin(b))
            f /= np.float32(np.sqrt(waves / 2.0))
            trabecular = np.where(in_cylinder, (0.3 - np.abs(f)) * scale, -n)
            r = np.sqrt(ex + ey + ((z - 0.5 * n) / (0.4 * n)) ** 2)
            ellipsoid = (1.0 - r) * 0.15 * n
            v = np.maximum(trabecular, ellipsoid)
            plane = 1000.0 + 1000.0 * (0.5 + 0.5 * np.tanh(v))
            out.write(np.round(plane).astype("<u2").tobytes())


def nifti_header(n):
    """A NIfTI-1 header (348 bytes and 4 of extension flags) for n^3 uint16 at 0.1 mm."""
    import struct
    h = bytearray(352)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, n, n, n, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, 512, 16)  # uint16
    struct.pack_into("<8f", h, 76, 1.0, 0.1, 0.1, 0.1, 1.0, 1.0, 1.0, 1.0)
    struct.pack_into("<f", h, 108, 352.0)
    struct.pack_into("<f", h, 112, 1.0)
    struct.pack_into("<h", h, 254, 1)  # sform: scanner
    for r, row in enumerate([[0.1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 0.1, 0]]):
        struct.pack_into("<4f", h, 280 + 16 * r, *row)
    h[344:348] = b"n+1\0"
    return bytes(h)


def tiff_slice(n, data):
    """An uncompressed little-endian 16-bit grayscale TIFF of n x n samples, one strip."""
    import struct
    entries = [(256, 4, n), (257, 4, n), (258, 3, 16), (259, 3, 1), (262, 3, 1), (273, 4, 0),
               (277, 3, 1), (278, 4, n), (279, 4, 2 * n * n), (339, 3, 1)]
    ifd_at = 8
    data_at = ifd_at + 2 + 12 * len(entries) + 4
    ifd = struct.pack("<H", len(entries))
    for tag, kind, value in entries:
        value = data_at if tag == 273 else value
        packed = struct.pack("<H", value) + b"\0\0" if kind == 3 else struct.pack("<I", value)
        ifd += struct.pack("<HHI", tag, kind, 1) + packed
    return b"II*\0" + struct.pack("<I", ifd_at) + ifd + struct.pack("<I", 0) + data


def container(raw, n, kind):
    """The field at n^3 in container `kind`, written from the raw file once."""
    if kind == "raw":
        return raw
    if kind == "nii.gz":
        path = raw.with_name(f"trabecular-{n}.nii.gz")
        if not path.exists():
            with open(path, "wb") as out:
                gz = subprocess.Popen(["gzip", "-1", "-c"], stdin=subprocess.PIPE, stdout=out)
                gz.stdin.write(nifti_header(n))
                with open(raw, "rb") as f:
                    while block := f.read(64 << 20):
                        gz.stdin.write(block)
                gz.stdin.close()
                if gz.wait() != 0:
                    sys.exit("gzip failed")
        return path
    folder = raw.with_name(f"trabecular-{n}-tiff")
    if not (folder / f"s{n - 1:05d}.tif").exists():
        folder.mkdir(exist_ok=True)
        with open(raw, "rb") as f:
            for z in range(n):
                (folder / f"s{z:05d}.tif").write_bytes(tiff_slice(n, f.read(2 * n * n)))
    return folder


def stored_bytes(path):
    """Bytes of a file, or of every file in a folder."""
    if path.is_dir():
        return sum(p.stat().st_size for p in path.iterdir())
    return path.stat().st_size


def drop_caches():
    """Whether the page cache could be dropped (root on Linux)."""
    try:
        os.sync()
        with open("/proc/sys/vm/drop_caches", "w") as f:
            f.write("3\n")
        return True
    except OSError:
        return False


def timed(cmd):
    """Seconds and peak resident MiB of a fresh process (GNU time), and its exit code."""
    full = ["/usr/bin/time", "-f", "%e %M"] + cmd
    p = subprocess.run(full, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    last = p.stderr.strip().splitlines()[-1].split()
    return float(last[0]), int(last[1]) / 1024.0, p.returncode, p.stderr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="512,1024")
    ap.add_argument("--limit", default="2G")
    ap.add_argument("--out", default=str(ROOT / "bench-out"))
    ap.add_argument("--mcube", default=str(ROOT / "target/release/mcube"))
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--input", default="raw", choices=["raw", "nii.gz", "tiff"])
    ap.add_argument("--no-estimate", action="store_true")
    ap.add_argument("--args", default="", help="more mcube options for every run (e.g. \"--keep-largest 1\")")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(exist_ok=True)
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        path = out / f"trabecular-{n}.raw"
        if not path.exists() or path.stat().st_size != 2 * n ** 3:
            started = time.time()
            generate(path, n)
            print(f"generated {path} in {time.time() - started:.0f} s", file=sys.stderr)
        path = container(path, n, args.input)
        size_mib = stored_bytes(path) / 2 ** 20
        cold = drop_caches()
        started = time.time()
        files = sorted(path.iterdir()) if path.is_dir() else [path]
        for part in range(0, len(files), 512):
            subprocess.run(["cat"] + [str(f) for f in files[part:part + 512]], stdout=subprocess.DEVNULL, check=True)
        read_s = time.time() - started
        layout = {"raw": ["--dims", f"{n},{n},{n}", "--dtype", "u16", "--spacing", "0.1,0.1,0.1"],
                  "nii.gz": [], "tiff": ["--spacing", "0.1,0.1,0.1"]}[args.input]
        base = [args.mcube, str(path)] + layout + ["--iso", "1500", "-q"] + args.args.split()
        streamed_out = "/dev/shm/ooc-stream.stl"
        drop_caches()
        s_cold, m_cold, code, err = timed(base + ["--stream", "--max-memory", args.limit, "-o", streamed_out])
        if code != 0:
            sys.exit(f"mcube --stream failed: {err}")
        s_warm, m_warm, _, _ = timed(base + ["--stream", "--max-memory", args.limit, "-o", streamed_out])
        row = dict(n=n, mib=size_mib, cold=cold, read=read_s, s_cold=s_cold, m_cold=m_cold, s_warm=s_warm,
                   m_warm=m_warm, mem=None)
        triangles = (os.path.getsize(streamed_out) - 84) // 50
        row["triangles"] = triangles
        if not args.no_memory:
            whole_out = "/dev/shm/ooc-whole.stl"
            s, m, code, err = timed(base + ["-o", whole_out])
            if code == 0:
                same = subprocess.run(["cmp", "-s", streamed_out, whole_out]).returncode == 0
                row["mem"] = (s, m, same)
                os.remove(whole_out)
            else:
                row["mem"] = ("failed", err.strip().splitlines()[0] if err.strip() else "", False)
        os.remove(streamed_out)
        if not args.no_estimate:
            report = "/dev/shm/ooc-estimate.json"
            s_est, m_est, code, err = timed(base + ["--estimate", "--max-memory", args.limit, "--report", report])
            if code != 0:
                sys.exit(f"mcube --estimate failed: {err}")
            with open(report) as f:
                peak = json.load(f)["estimated_peak_memory"]
            os.remove(report)
            row["estimate"] = (s_est, m_est, peak["streamed_bytes"] / 2 ** 20, peak["in_memory_bytes"] / 2 ** 20)
        rows.append(row)
    print(f"input: {args.input}, --max-memory {args.limit}{', ' + args.args if args.args else ''}")
    print(f"| n^3 | file MiB | triangles | read s (MB/s){'' if all(r['cold'] for r in rows) else ' (cache not dropped)'} "
          f"| --stream cold s | peak MiB | --stream warm s | peak MiB | in memory s | peak MiB | same bytes |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        mem = r["mem"]
        if mem is None:
            m = "| | | "
        elif mem[0] == "failed":
            m = f"| failed | | "
        else:
            m = f"| {mem[0]:.2f} | {mem[1]:.0f} | {'yes' if mem[2] else 'NO'} "
        mb_s = r["mib"] * 1.048576 / r["read"] if r["read"] > 0 else float("inf")
        print(f"| {r['n']} | {r['mib']:.0f} | {r['triangles']} | {r['read']:.2f} ({mb_s:.0f}) | {r['s_cold']:.2f} "
              f"| {r['m_cold']:.0f} | {r['s_warm']:.2f} | {r['m_warm']:.0f} {m}|")
    if args.no_estimate:
        return
    print()
    print("| n^3 | --estimate s | its peak MiB | predicted streamed MiB | measured (warm) | "
          "predicted in memory MiB | measured |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        s_est, m_est, p_stream, p_mem = r["estimate"]
        mem = r["mem"]
        measured = f"{mem[1]:.0f}" if mem and mem[0] != "failed" else ""
        print(f"| {r['n']} | {s_est:.2f} | {m_est:.0f} | {p_stream:.0f} | {r['m_warm']:.0f} | {p_mem:.0f} | {measured} |")


if __name__ == "__main__":
    main()
