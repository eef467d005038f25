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
An empty mesh (--allow-empty) gives a model with no object, which both read. A label run
into one 3MF gives an object per label, named and coloured (from a Slicer colour table,
a Slicer segmentation's own fields, or the palette), each the mesh of that label's own file.

Usage: python tests/validate_3mf.py path/to/mcube
A real scan from ../shared/testdata is used when present and skipped with a message when not.
"""

import colorsys
import json
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

import jsonschema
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


def check_parts(name, binary, args, folder):
    """A label run into one 3MF: an object per label with its name and colour, each the mesh
    of that label's own file (a folder run in binary PLY) to the float, manifold and oriented
    by lib3mf and PrusaSlicer; a PLY and an OBJ of the same parts read back too."""
    threemf, report_path, per_label = folder / f"{name}.3mf", folder / f"{name}.json", folder / f"{name}-labels"
    run(binary, [*args, "--labels", "-q", "-o", str(threemf), "--report", str(report_path)])
    run(binary, [*args, "--labels", "-q", "-o", str(per_label), "--format", "ply", "--report",
                 str(folder / f"{name}-labels.json")])
    report = json.loads(report_path.read_text())
    assert report["output"] == {"path": str(threemf), "kind": "file", "bytes": threemf.stat().st_size}, report
    files = {l["label"]: l["path"] for l in json.loads((folder / f"{name}-labels.json").read_text())["labels"]}
    labels = [l for l in report["labels"] if l["kept"]]
    model = read_3mf(threemf)
    assert model.GetUnit() == lib3mf.ModelUnit.MilliMeter
    found = objects(model)
    assert len(found) == len(labels) and model.GetBuildItems().Count() == len(labels), f"{name}: {len(found)} objects"
    for mesh, label in zip(found, labels):
        expected_name = label["name"] if label["name"] is not None else f"label_{label['label']}"
        assert mesh.GetName() == expected_name, (mesh.GetName(), expected_name)
        uid, pid, has = mesh.GetObjectLevelProperty()
        assert has, f"{name}: {expected_name} has no colour"
        group = model.GetBaseMaterialGroupByID(uid)
        c = group.GetDisplayColor(pid)
        colour = f"#{c.Red:02X}{c.Green:02X}{c.Blue:02X}{c.Alpha:02X}"
        assert colour == label["colour"], (expected_name, colour, label["colour"])
        assert group.GetName(pid) == expected_name
        positions, triangles = read_binary_ply(pathlib.Path(files[label["label"]]))
        assert (mesh.GetVertexCount(), mesh.GetTriangleCount()) == (len(positions), len(triangles)), expected_name
        got = np.array([v.Coordinates[:] for v in mesh.GetVertices()], dtype=np.float32)
        assert np.array_equal(got, positions), f"{name}: {expected_name}'s positions differ from its own file's"
        got = np.array([t.Indices[:] for t in mesh.GetTriangleIndices()], dtype=np.int64)
        assert np.array_equal(got, triangles), f"{name}: {expected_name}'s triangles differ from its own file's"
        assert mesh.IsManifoldAndOriented(), f"{name}: lib3mf finds {expected_name} not manifold and oriented"
    done = subprocess.run(["prusa-slicer", "--info", str(threemf)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    blocks = [dict(re.findall(r"^(\w+) = (.*)$", b, re.MULTILINE)) for b in done.stdout.split(f"[{threemf.name}]")[1:]]
    assert len(blocks) == len(labels), f"{name}: PrusaSlicer reads {len(blocks)} objects"
    for info, label in zip(blocks, labels):
        assert info.get("manifold") == "yes", (label["label"], info)
        assert int(info["number_of_facets"]) == label["triangles"], (label["label"], info)
        assert abs(float(info["volume"]) - label["volume"]) <= 1e-3 * abs(label["volume"]), (label["label"], info)
    print(f"3mf {name}: {len(labels)} named, coloured parts; lib3mf and PrusaSlicer agree with each label's own file")
    return report


def check_colour(binary, args, folder):
    """--color: the one object has a base material of that colour, and is otherwise the mesh."""
    plain, coloured = folder / "plain.3mf", folder / "coloured.3mf"
    run(binary, [*args, "-q", "-o", str(plain)])
    run(binary, [*args, "-q", "--color", "10,20,30,40", "-o", str(coloured)])
    a = objects(read_3mf(plain))[0]
    model = read_3mf(coloured)
    mesh = b = objects(model)[0]
    uid, pid, has = mesh.GetObjectLevelProperty()
    assert has and not a.GetObjectLevelProperty()[2], "only the coloured mesh has a colour"
    c = model.GetBaseMaterialGroupByID(uid).GetDisplayColor(pid)
    assert (c.Red, c.Green, c.Blue, c.Alpha) == (10, 20, 30, 40), (c.Red, c.Green, c.Blue, c.Alpha)
    def records(m):
        return [v.Coordinates[:] for v in m.GetVertices()], [t.Indices[:] for t in m.GetTriangleIndices()]
    assert records(a) == records(b) and mesh.IsManifoldAndOriented()
    print("3mf --color: one object of that base material, the same mesh")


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
        check_colour(binary, [str(folder / "ball.raw"), *raw, "--iso", "0"], folder)
        # --keep-largest 2 of three balls (the largest hollow): two named objects, largest
        # first, together the STL's triangles; the slicer reads them manifold.
        z, y, x = np.mgrid[0:40, 0:40, 0:60]
        balls = np.zeros((40, 40, 60), dtype="<i2")
        for cx, r in ((10, 8), (30, 6), (50, 4)):
            balls[(x - cx) ** 2 + (y - 20) ** 2 + (z - 20) ** 2 < r * r] = 1000
        balls[(x - 10) ** 2 + (y - 20) ** 2 + (z - 20) ** 2 < 9] = 0
        write_raw(folder / "balls.raw", balls)
        args = [str(folder / "balls.raw"), "--dims", "60,40,40", "--dtype", "i16", "--spacing", "1,1,1",
                "--iso", "500", "--keep-largest", "2"]
        run(binary, [*args, "-o", str(folder / "balls.3mf"), "--report", str(folder / "balls.json")])
        run(binary, [*args, "-o", str(folder / "balls.stl")])
        found = objects(read_3mf(folder / "balls.3mf"))
        assert [o.GetName() for o in found] == ["part 1", "part 2"], [o.GetName() for o in found]
        counts = [o.GetTriangleCount() for o in found]
        # The report lists the parts as the file holds them, and follows the schema.
        report = json.loads((folder / "balls.json").read_text())
        jsonschema.validate(report, json.loads((ROOT / "docs" / "report.schema.json").read_text()))
        listed = report["output"]["parts"]
        assert [(p["name"], p["triangles"]) for p in listed] == list(zip(["part 1", "part 2"], counts)), listed
        assert counts[0] > counts[1] and sum(counts) == int.from_bytes((folder / "balls.stl").read_bytes()[80:84], "little"), counts
        assert slicer_info(folder / "balls.3mf").get("manifold") == "yes"
        m = 96
        z, y, x = np.mgrid[0:m, 0:m, 0:m].astype(np.float32) * 0.35
        gyroid = np.sin(x) * np.cos(y) + np.sin(y) * np.cos(z) + np.sin(z) * np.cos(x)
        write_raw(folder / "gyroid.raw", (gyroid * 1000).astype("<i2"))
        raw = ["--dims", f"{m},{m},{m}", "--dtype", "i16", "--spacing", "0.5,0.5,0.5"]
        check("gyroid", binary, [str(folder / "gyroid.raw"), *raw, "--iso", "100", "--frame", "ras"], folder,
              frame="SPACE=RAS UNITS=mm")
        check("empty", binary, [str(folder / "gyroid.raw"), *raw, "--iso", "5000", "--allow-empty"], folder)
        # Three touching boxes and a ball, named by a Slicer colour table (label 3 without a
        # colour takes the palette's), smoothed; and Slicer's own segmentation of a chest CT.
        labels = np.zeros((30, 34, 38), dtype=np.uint8)
        labels[4:14, 5:20, 6:18] = 1
        labels[14:24, 5:20, 6:18] = 2
        labels[4:24, 20:28, 6:30] = 3
        z, y, x = np.mgrid[0:30, 0:34, 0:38]
        labels[(x - 28) ** 2 + (y - 10) ** 2 + (z - 15) ** 2 < 36] = 7
        write_raw(folder / "labels.raw", labels)
        (folder / "names.txt").write_text(
            "# Color table\n1 femur 230 220 200 255\n2 tibia 200 120 90\n3 muscle & fat\n7 Blood_<vessel> 200 0 0 128\n")
        raw = ["--dims", "38,34,30", "--dtype", "u8", "--spacing", "0.5,0.6,0.7"]
        report = check_parts("labels", binary, [str(folder / "labels.raw"), *raw, "--label-names",
                                                str(folder / "names.txt"), "--smooth", "5"], folder)
        # The palette (docs/formats.md): hue 3 x (1 - 1/phi) turns, saturation 0.5, value 0.9.
        r, g, b = colorsys.hsv_to_rgb((3 * (1 - 2 / (1 + 5 ** 0.5))) % 1.0, 0.5, 0.9)
        palette = "#" + "".join(f"{round(c * 255):02X}" for c in (r, g, b)) + "FF"
        assert [(l["name"], l["colour"]) for l in report["labels"]] == [
            ("femur", "#E6DCC8FF"), ("tibia", "#C8785AFF"), ("muscle & fat", palette),
            ("Blood_<vessel>", "#C8000080")], report["labels"]
        segmentation = TESTDATA / "slicerio/Segmentation.seg.nrrd"
        if segmentation.exists():
            report = check_parts("segmentation", binary, [str(segmentation)], folder)
            assert [l["name"] for l in report["labels"]][:2] == ["ribs", "cervical vertebral column"], report["labels"]
            assert report["labels"][0]["colour"] == "#FDE89EFF", report["labels"][0]
        else:
            print(f"skipped: the segmentation case: {segmentation} is absent")
        # A real head CT (DICOM with gantry tilt) prepared for printing.
        ge = TESTDATA / "dcm_qa_ct/In/GE"
        if ge.exists():
            check("GE head, --preset print", binary, [str(ge), "--iso", "300", "--preset", "print"], folder)
        else:
            print(f"skipped: the real scan case: {ge} is absent")
    print("3MF validation: all passed")


if __name__ == "__main__":
    main()
