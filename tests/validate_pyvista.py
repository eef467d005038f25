"""Validate mcube's output with pyvista, the library a user would open it with.

For each case the script writes an input volume, runs the mcube binary, loads the mesh with
pyvista and asserts: no open edges, manifold, a single connected surface where one is
expected, and area and volume equal to what mcube itself reported (its summary line). One
case is written in every format and mode (binary and ASCII STL, binary and ASCII PLY, OBJ):
pyvista must read each, find it closed, and measure the same area and volume in all of
them to 1e-6 relative.

Usage: python tests/validate_pyvista.py path/to/mcube
Real scans from ../shared/testdata are used when present and skipped with a message when not.
"""

import pathlib
import re
import subprocess
import sys
import tempfile

import numpy as np
import pyvista as pv

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTDATA = ROOT.parent / "shared" / "testdata"
SUMMARY = re.compile(r"area ([0-9.]+) mm\^2, volume ([0-9.]+) mL, closed (\w+), manifold (\w+), oriented (\w+), (\d+) components")


def run_mcube(binary, args):
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"mcube {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")
    match = SUMMARY.search(done.stderr)
    if not match:
        raise AssertionError(f"no summary line in:\n{done.stderr}")
    area, volume_ml, closed, manifold, oriented, components = match.groups()
    return float(area), float(volume_ml) * 1000.0, (closed, manifold, oriented), int(components)


def check(name, binary, args, stl, components=None):
    area, volume, flags, reported_components = run_mcube(binary, [*args, "-o", str(stl)])
    assert flags == ("yes", "yes", "yes"), f"{name}: mcube reports {flags}"
    mesh = pv.read(str(stl))
    assert mesh.n_cells > 0, f"{name}: empty mesh"
    assert mesh.n_open_edges == 0, f"{name}: {mesh.n_open_edges} open edges"
    assert mesh.is_manifold, f"{name}: pyvista finds the mesh non-manifold"
    # pyvista (VTK's STL reader) merges coincident points; equal counts mean none coincide.
    pieces = mesh.connectivity().get_array("RegionId").max() + 1
    assert pieces == reported_components, f"{name}: pyvista finds {pieces} components, mcube {reported_components}"
    if components is not None:
        assert pieces == components, f"{name}: {pieces} components, expected {components}"
    # mcube prints area to 0.1 mm^2 and volume to 1 mm^3 (0.001 mL).
    assert abs(mesh.area - area) <= max(1e-5 * area, 0.06), f"{name}: area {mesh.area} vs {area}"
    assert abs(mesh.volume - volume) <= max(1e-5 * volume, 0.6), f"{name}: volume {mesh.volume} vs {volume}"
    print(f"ok {name}: {mesh.n_cells} triangles, area {mesh.area:.1f} mm^2, volume {mesh.volume / 1000:.3f} mL")


def write_raw(path, array):
    # mcube's raw layout is x fastest: a (z, y, x) C-order array.
    path.write_bytes(np.ascontiguousarray(array).tobytes())


def main():
    binary = sys.argv[1]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)

        z, y, x = np.mgrid[0:48, 0:56, 0:64].astype(np.float64)
        r = np.sqrt(((x - 31.3) * 0.8) ** 2 + ((y - 27.8) * 0.8) ** 2 + ((z - 23.6) * 1.0) ** 2)
        ball = np.round(1000 * np.tanh((18.0 - r) / 2.0)).astype("<i2")
        write_raw(tmp / "ball.raw", ball)
        raw = ["--dims", "64,56,48", "--dtype", "i16", "--spacing", "0.8,0.8,1"]
        check("int16 ball", binary, [str(tmp / "ball.raw"), *raw, "--iso", "0"], tmp / "ball.stl", components=1)

        formats = {"stl": [], "ascii.stl": ["--ascii"], "ply": [], "ascii.ply": ["--ascii"], "obj": []}
        measured = {}
        for name, extra in formats.items():
            out = tmp / f"ball.{name}"
            check(f"int16 ball as {name}", binary, [str(tmp / "ball.raw"), *raw, "--iso", "0", *extra], out, components=1)
            mesh = pv.read(str(out))
            measured[name] = (mesh.area, mesh.volume)
        area0, volume0 = measured["ply"]
        for name, (area, volume) in measured.items():
            assert abs(area / area0 - 1) < 1e-6 and abs(volume / volume0 - 1) < 1e-6, f"{name}: {area} {volume} vs ply {area0} {volume0}"
        print(f"ok every format: the same area and volume to 1e-6 in {', '.join(measured)}")

        # Integer data where many samples equal the iso value exactly.
        ties = ((x.astype(int) + 2 * y.astype(int) + 3 * z.astype(int)) % 4).astype("<i2")
        write_raw(tmp / "ties.raw", ties)
        check("tie-heavy levels", binary, [str(tmp / "ties.raw"), *raw, "--iso", "1"], tmp / "ties.stl")

        g = np.mgrid[0:40, 0:40, 0:40].astype(np.float64) * (2 * np.pi / 13.0)
        gyroid = (np.sin(g[2]) * np.cos(g[1]) + np.sin(g[1]) * np.cos(g[0]) + np.sin(g[0]) * np.cos(g[2])).astype("<f4")
        write_raw(tmp / "gyroid.raw", gyroid)
        gy = ["--dims", "40,40,40", "--dtype", "f32", "--spacing", "0.5,0.5,0.5"]
        check("float32 gyroid", binary, [str(tmp / "gyroid.raw"), *gy, "--iso", "0"], tmp / "gyroid.stl")

        real = [
            ("niivue-demo-images/CT_AVM.nii.gz", "300"),
            ("nibabel/anatomical.nii", "5000"),
            ("dcm_qa_ct/In/GE", "300"),  # DICOM, gantry tilt and uneven spacing
            ("dcm_qa_ct/In/Philips/S21570", "300"),  # a DICOM study folder
        ]
        for relative, iso in real:
            path = TESTDATA / relative
            if not path.exists():
                print(f"skipped {relative}: {path} is absent")
                continue
            check(relative, binary, [str(path), "--iso", iso], tmp / "real.stl")
    print("pyvista validation: all passed")


if __name__ == "__main__":
    main()
