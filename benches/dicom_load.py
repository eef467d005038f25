"""Loading a DICOM series: mcube against dcm2niix, on the same machine, in one run.

Writes the 512 x 512 x 400 CT phantom of compare.py as a DICOM series (one file per slice,
uint16 with RescaleIntercept -1024, 0.7 x 0.7 x 1.0 mm) into --out, uncompressed and (with
pylibjpeg-openjpeg) as JPEG 2000 lossless, then times, as fresh processes, median of --runs:

  mcube     `mcube info --stats DIR`: the header pass over every file, the decode of every
            slice into the HU volume (rescale, i16) and one pass for the value range;
  dcm2niix  `dcm2niix -z n -o OUT DIR`: its header pass, decode and an uncompressed NIfTI
            written to OUT (on /dev/shm when there is one, so the disk adds nothing).

CPU % is (user + system) / wall from GNU time: above 100 % means both cores worked.

Usage: .venv/bin/pip install -r benches/requirements.txt  (pydicom, pylibjpeg, pylibjpeg-openjpeg)
       apt-get install dcm2niix
       .venv/bin/python benches/dicom_load.py [--runs 5] [--out bench-out]
"""

import argparse
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))
from compare import ct_phantom  # noqa: E402

NX, NY, NZ = 512, 512, 400


def write_series(raw, folder, compress):
    import pydicom
    from pydicom.dataset import FileDataset, FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, JPEG2000Lossless, generate_uid

    folder.mkdir(parents=True, exist_ok=True)
    volume = np.fromfile(raw, dtype="<i2").reshape(NZ, NY, NX)
    series = generate_uid(entropy_srcs=["mcube dicom_load benchmark", str(compress)])
    for k in range(NZ):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid(entropy_srcs=[series, str(k)])
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = FileDataset(str(folder / f"IM{k:04d}"), {}, file_meta=meta, preamble=b"\0" * 128)
        ds.SOPClassUID = CTImageStorage
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.Modality = "CT"
        ds.PatientName = "Phantom^CT"
        ds.PatientID = "mcube-bench"
        ds.StudyInstanceUID = generate_uid(entropy_srcs=["mcube dicom_load study"])
        ds.SeriesInstanceUID = series
        ds.FrameOfReferenceUID = generate_uid(entropy_srcs=["mcube dicom_load frame"])
        ds.SeriesNumber = 2
        ds.InstanceNumber = k + 1
        ds.ImagePositionPatient = [-178.85, -178.85, float(k) - 199.5]
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.PixelSpacing = [0.7, 0.7]
        ds.SliceThickness = 1.0
        ds.Rows, ds.Columns = NY, NX
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
        ds.PixelRepresentation = 0
        ds.RescaleSlope, ds.RescaleIntercept = 1, -1024
        stored = (volume[k].astype(np.int32) + 1024).astype("<u2")
        ds.PixelData = stored.tobytes()
        if compress:
            ds.compress(JPEG2000Lossless, stored)
        ds.save_as(folder / f"IM{k:04d}", enforce_file_format=True)


def measured(cmd):
    """(wall s, CPU % from GNU time) of a fresh process."""
    with tempfile.NamedTemporaryFile("r") as t:
        started = time.perf_counter()
        done = subprocess.run(["/usr/bin/time", "-f", "%U %S", "-o", t.name, *map(str, cmd)], capture_output=True)
        wall = time.perf_counter() - started
        user, system = map(float, open(t.name).read().split()[-2:])
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed:\n{done.stderr.decode()}")
    return wall, 100.0 * (user + system) / wall


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "bench-out"))
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mcube = ROOT / "target" / "release" / "mcube"
    dcm2niix = shutil.which("dcm2niix")
    if dcm2niix is None:
        sys.exit("dcm2niix is not installed (Debian package dcm2niix)")
    raw = out / "ct.raw"
    if not raw.exists():
        ct_phantom(raw)
    folders = {"uncompressed": (out / "ct-dicom", False)}
    try:
        import openjpeg  # noqa: F401

        folders["JPEG 2000 lossless"] = (out / "ct-dicom-j2k", True)
    except ImportError:
        print("pylibjpeg-openjpeg is missing: JPEG 2000 skipped", file=sys.stderr)
    nifti_dir = pathlib.Path(tempfile.mkdtemp(dir="/dev/shm" if os.path.isdir("/dev/shm") else None))
    rows = []
    for name, (folder, compress) in folders.items():
        if not (folder / f"IM{NZ - 1:04d}").exists():
            print(f"writing the {name} series to {folder} ...", file=sys.stderr)
            write_series(raw, folder, compress)
        commands = {
            "mcube": [mcube, "info", "--stats", folder],
            "dcm2niix": [dcm2niix, "-z", "n", "-b", "n", "-o", nifti_dir, "-f", "ct", folder],
        }
        for cmd in commands.values():  # warm the page cache
            measured(cmd)
        times = {k: [] for k in commands}
        for _ in range(args.runs):
            for k, cmd in commands.items():
                times[k].append(measured(cmd))
        med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v)) for k, v in times.items()}
        rows.append((name, med))
    shutil.rmtree(nifti_dir, ignore_errors=True)
    version = subprocess.run([dcm2niix, "-v"], capture_output=True, text=True).stdout.strip().splitlines()
    print(f"machine: {os.cpu_count()} cores; {version[0] if version else 'dcm2niix'}; runs {args.runs} (medians)\n")
    print("| series | mcube s | mcube CPU % | dcm2niix s | dcm2niix CPU % | dcm2niix / mcube |")
    print("|---|---|---|---|---|---|")
    for name, med in rows:
        (mw, mc), (dw, dc) = med["mcube"], med["dcm2niix"]
        print(f"| {name} | {mw:.3f} | {mc:.0f} | {dw:.3f} | {dc:.0f} | {dw / mw:.2f}x |")


if __name__ == "__main__":
    main()
