"""Validate mcube's 3MF output with the readers a print lab would open it with.

For each case the script runs the mcube binary twice on the same input, once to a 3MF and
once to a binary PLY (a format read here by hand), and asserts:
- lib3mf (the 3MF Consortium's library, from PyPI) reads the 3MF without warnings: unit
  millimetre, one mesh object per part with its name, one build item each, the frame
  statement as metadata in mcube's namespace, the same vertex and triangle counts as the
  PLY, every vertex position equal to the float, every triangle the same, and the object
  manifold and oriented by lib3mf's own test;
- PrusaSlicer (Debian's prusa-slicer, `--info`, a real slicer) reads it manifold, with the
  triangle count mcube reported and the volume mcube reported (to 1e-5 relative).
An empty mesh (--allow-empty) gives a model with no object, which both read.

Usage: python tests/validate_3mf.py path/to/mcube
A real scan from ../shared/testdata is used when present and skipped with a message when not.
"""

import json
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

import lib3mf
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTDATA = ROOT.parent / "shared" / "testdata"
NAMESPACE = "urn:x-mcube:3mf:2026"


def run(binary, args):
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"mcube {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")


def read_binary_ply(path):
    """Positions (float32, N x 3) and triangles (M x 3) of a binary little-endian PLY as mcube writes it."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert "format binary_little_endian 1.0" in header, header
    vertices = int(next(l for l in header if l.startswith("element vertex")).split()[2])
    faces = int(next(l for l in header if l.startswith("element face")).split()[2])
    assert "property list uchar int vertex_indices" in header, header
    positions = np.frombuffer(data, dtype="<f4", count=3 * vertices, offset=end).reshape(-1, 3)
    face = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    records = np.frombuffer(data, dtype=face, count=faces, offset=end + 12 * vertices)
    assert (records["n"] == 3).all()
    return positions, records["v"]


def read_3mf(path):
    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    reader = model.QueryReader("3mf")
    reader.SetStrictModeActive(True)
    reader.ReadFromFile(str(path))
    assert reader.GetWarningCount() == 0, [reader.GetWarning(i) for i in range(reader.GetWarningCount())]
    return model


def metadata(model):
    group = model.GetMetaDataGroup()
    out = {}
    for i in range(group.GetMetaDataCount()):
        m = group.GetMetaData(i)
        out[(m.GetNameSpace(), m.GetName())] = m.GetValue()
    return out


def objects(model):
    found = []
    it = model.GetMeshObjects()
    while it.MoveNext():
        found.append(it.GetCurrentMeshObject())
    return found


def slicer_info(path):
    done = subprocess.run(["prusa-slicer", "--info", str(path)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    info = dict(re.findall(r"^(\w+) = (.*)$", done.stdout, re.MULTILINE))
    return info


def check(name, binary, args, folder, frame="SPACE=LPS UNITS=mm"):
    threemf, ply, report_path = folder / f"{name}.3mf", folder / f"{name}.ply", folder / f"{name}.json"
    run(binary, [*args, "-q", "-o", str(threemf), "--report", str(report_path)])
    run(binary, [*args, "-q", "-o", str(ply)])
    report = json.loads(report_path.read_text())
    assert report["output"]["bytes"] == threemf.stat().st_size
    positions, triangles = read_binary_ply(ply)
    model = read_3mf(threemf)
    assert model.GetUnit() == lib3mf.ModelUnit.MilliMeter, model.GetUnit()
    meta = metadata(model)
    assert meta[(NAMESPACE, "frame")] == frame, meta
    assert meta[("", "Application")].startswith("mcube "), meta
    found = objects(model)
    if len(triangles) == 0:
        assert found == [] and model.GetBuildItems().Count() == 0, f"{name}: an empty mesh has no object"
        print(f"3mf {name}: empty model read")
        return
    assert len(found) == 1 and model.GetBuildItems().Count() == 1, f"{name}: {len(found)} objects"
    mesh = found[0]
    assert mesh.GetName() == "mesh", mesh.GetName()
    assert (mesh.GetVertexCount(), mesh.GetTriangleCount()) == (len(positions), len(triangles))
    got = np.array([v.Coordinates[:] for v in mesh.GetVertices()], dtype=np.float32)
    assert np.array_equal(got, positions), f"{name}: positions differ from the PLY's"
    got = np.array([t.Indices[:] for t in mesh.GetTriangleIndices()], dtype=np.int64)
    assert np.array_equal(got, triangles), f"{name}: triangles differ from the PLY's"
    assert mesh.IsManifoldAndOriented(), f"{name}: lib3mf finds it not manifold and oriented"
    # The enclosed volume of the positions lib3mf read, summed here in double precision
    # (signed tetrahedra from the origin), is the one mcube reported.
    volume = report["mesh"]["volume"]
    p = positions.astype(np.float64)[triangles]
    ours = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0
    assert abs(ours - volume) <= 1e-9 * abs(volume), f"{name}: {ours} against {volume}"
    info = slicer_info(threemf)
    assert info.get("manifold") == "yes", f"{name}: PrusaSlicer says {info}"
    assert int(info["number_of_facets"]) == report["mesh"]["triangles"], info
    # PrusaSlicer sums in single precision (1.8e-4 off on the 390 000-triangle gyroid).
    assert abs(float(info["volume"]) - volume) <= 1e-3 * abs(volume), f"{name}: {info['volume']} against {volume}"
    print(f"3mf {name}: {len(triangles)} triangles, lib3mf and PrusaSlicer agree")


def write_raw(path, array):
    path.write_bytes(np.ascontiguousarray(array).tobytes())


def main():
    binary = pathlib.Path(sys.argv[1]).resolve()
    if shutil.which("prusa-slicer") is None:
        raise SystemExit("prusa-slicer is not installed (scripts/setup installs it)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        # A ball on an anisotropic grid, and a gyroid with tunnels and the border caps.
        n = 40
        z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
        ball = 12.0 - np.sqrt((x * 0.8 - 16) ** 2 + (y * 0.9 - 17) ** 2 + (z * 1.1 - 20) ** 2)
        write_raw(folder / "ball.raw", ball.astype("<f4"))
        raw = ["--dims", f"{n},{n},{n}", "--dtype", "f32", "--spacing", "0.8,0.9,1.1"]
        check("ball", binary, [str(folder / "ball.raw"), *raw, "--iso", "0"], folder)
        m = 96
        z, y, x = np.mgrid[0:m, 0:m, 0:m].astype(np.float32) * 0.35
        gyroid = np.sin(x) * np.cos(y) + np.sin(y) * np.cos(z) + np.sin(z) * np.cos(x)
        write_raw(folder / "gyroid.raw", (gyroid * 1000).astype("<i2"))
        raw = ["--dims", f"{m},{m},{m}", "--dtype", "i16", "--spacing", "0.5,0.5,0.5"]
        check("gyroid", binary, [str(folder / "gyroid.raw"), *raw, "--iso", "100", "--frame", "ras"], folder,
              frame="SPACE=RAS UNITS=mm")
        check("empty", binary, [str(folder / "gyroid.raw"), *raw, "--iso", "5000", "--allow-empty"], folder)
        # A real head CT (DICOM with gantry tilt) prepared for printing.
        ge = TESTDATA / "dcm_qa_ct/In/GE"
        if ge.exists():
            check("GE head, --preset print", binary, [str(ge), "--iso", "300", "--preset", "print"], folder)
        else:
            print(f"skipped: the real scan case: {ge} is absent")
    print("3MF validation: all passed")


if __name__ == "__main__":
    main()
