"""Validate mcube's output with pyvista, the library a user would open it with.

For each case the script writes an input volume, runs the mcube binary, loads the mesh with
pyvista and asserts: no open edges, manifold, a single connected surface where one is
expected, and area and volume equal to what mcube itself reported in its JSON report
(--report) to 1e-6 relative. Every report is validated against docs/report.schema.json.
One case is written in every format and mode (binary and ASCII STL, binary and ASCII PLY,
OBJ): pyvista must read each and find it closed. Preview pictures (--preview) are read
back with Pillow: size, mode and text as reported, and a ball drawn as a disc of its radius
in every view at the reported scale.

Usage: python tests/validate_pyvista.py path/to/mcube
Real scans from ../shared/testdata are used when present and skipped with a message when not.
"""

import json
import pathlib
import re
import subprocess
import sys
import tempfile

import jsonschema
import numpy as np
import pyvista as pv
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTDATA = ROOT.parent / "shared" / "testdata"
SCHEMA = json.loads((ROOT / "docs" / "report.schema.json").read_text())
LABELS_SCHEMA = json.loads((ROOT / "docs" / "report-labels.schema.json").read_text())
FAILED_SCHEMA = json.loads((ROOT / "docs" / "report-failed.schema.json").read_text())
SUMMARY = re.compile(
    r"area ([0-9.]+) mm\^2, volume ([0-9.]+) mL, closed (\w+), manifold (\w+), oriented (\w+), clean (\w+), (\d+) components?, check (\w+)"
)


def run_mcube(binary, args):
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"mcube {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")
    match = SUMMARY.search(done.stderr)
    if not match:
        raise AssertionError(f"no summary line in:\n{done.stderr}")
    area, volume_ml, closed, manifold, oriented, clean, components, verdict = match.groups()
    return float(area), float(volume_ml) * 1000.0, (closed, manifold, oriented, clean, verdict), int(components)


def check(name, binary, args, stl, components=None):
    report_path = stl.with_name(stl.name + ".report.json")
    area, volume, flags, reported_components = run_mcube(binary, [*args, "-o", str(stl), "--report", str(report_path)])
    assert flags == ("yes", "yes", "yes", "yes", "passed"), f"{name}: mcube reports {flags}"
    report = json.loads(report_path.read_text())
    jsonschema.validate(report, SCHEMA)
    assert report["mesh"]["checks"]["passed"], f"{name}: {report['mesh']['checks']['defects']}"
    assert report["status"] == "ok" and report["error"] is None, f"{name}: status {report['status']}"
    assert report["output"]["bytes"] == stl.stat().st_size, f"{name}: report says {report['output']['bytes']} bytes"
    mesh = pv.read(str(stl))
    assert mesh.n_cells > 0, f"{name}: empty mesh"
    assert mesh.n_cells == report["mesh"]["triangles"], f"{name}: {mesh.n_cells} cells"
    assert mesh.n_open_edges == 0, f"{name}: {mesh.n_open_edges} open edges"
    assert mesh.is_manifold, f"{name}: pyvista finds the mesh non-manifold"
    # pyvista (VTK's STL reader) merges coincident points; equal counts mean none coincide.
    pieces = mesh.connectivity().get_array("RegionId").max() + 1
    assert pieces == reported_components == report["mesh"]["components"], f"{name}: pyvista finds {pieces} components, mcube {reported_components}"
    if components is not None:
        assert pieces == components, f"{name}: {pieces} components, expected {components}"
    # The report holds the exact sums; the summary line their rounded values.
    exact_area, exact_volume = report["mesh"]["area"], report["mesh"]["volume"]
    assert abs(mesh.area / exact_area - 1) < 1e-6, f"{name}: area {mesh.area} vs report {exact_area}"
    assert abs(mesh.volume / exact_volume - 1) < 1e-6, f"{name}: volume {mesh.volume} vs report {exact_volume}"
    assert abs(area - exact_area) <= 0.06 and abs(volume - exact_volume) <= 0.6, f"{name}: summary line disagrees"
    print(f"ok {name}: {mesh.n_cells} triangles, area {mesh.area:.1f} mm^2, volume {mesh.volume / 1000:.3f} mL")


def check_labels(name, binary, args, folder, voxel_mm3, counts):
    """A label run: the report validates, and every label's file is closed, manifold, has
    the report's area and volume, and encloses its voxels' volume within 0.5 %."""
    report_path = folder.with_name(folder.name + ".report.json")
    done = subprocess.run([binary, *args, "-o", str(folder), "--report", str(report_path)], capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"mcube {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")
    report = json.loads(report_path.read_text())
    jsonschema.validate(report, LABELS_SCHEMA)
    assert [l["label"] for l in report["labels"]] == sorted(counts), f"{name}: labels {report['labels']}"
    for entry in report["labels"]:
        mesh = pv.read(entry["path"])
        label = entry["label"]
        assert entry["checks"]["passed"], f"{name} label {label}: {entry['checks']['defects']}"
        assert mesh.n_cells == entry["triangles"], f"{name} label {label}: {mesh.n_cells} cells"
        assert mesh.n_open_edges == 0 and mesh.is_manifold, f"{name} label {label}: not closed and manifold"
        assert abs(mesh.volume / entry["volume"] - 1) < 1e-6, f"{name} label {label}: volume {mesh.volume}"
        expected = counts[label] * voxel_mm3
        assert abs(mesh.volume / expected - 1) < 0.005, f"{name} label {label}: {mesh.volume} mm^3, voxels {expected}"
    print(f"ok {name}: {len(report['labels'])} labels, closed and manifold, volumes within 0.5 % of their voxels")


def check_label_parts(name, binary, args, folder):
    """A label run into one PLY and one OBJ: pyvista reads every part (the PLY's vertex
    colours, the OBJ's groups and materials), each the mesh of that label's own file."""
    run = lambda extra: subprocess.run([binary, *args, *extra], capture_output=True, text=True, check=True)
    run(["-o", str(folder), "--format", "ply", "--report", str(folder) + ".json"])
    run(["-o", str(folder) + ".ply", "--report", str(folder) + ".ply.json"])
    run(["-o", str(folder) + ".obj", "-q"])
    report = json.loads(pathlib.Path(str(folder) + ".ply.json").read_text())
    jsonschema.validate(report, LABELS_SCHEMA)
    own = [pv.read(entry["path"]) for entry in json.loads(pathlib.Path(str(folder) + ".json").read_text())["labels"]]
    ply, obj = pv.read(str(folder) + ".ply"), pv.read(str(folder) + ".obj")
    assert ply.n_points == sum(m.n_points for m in own) and ply.n_cells == sum(m.n_cells for m in own), name
    assert np.array_equal(ply.points, np.concatenate([m.points for m in own])), f"{name}: PLY positions"
    # VTK's OBJ reader parses text to within a unit in the last place of the float.
    ulp = np.spacing(np.abs(ply.points).astype(np.float32))
    assert (np.abs(obj.points.astype(np.float32) - ply.points) <= ulp).all(), f"{name}: OBJ positions"
    # Every vertex has its part's colour; the OBJ's groups and materials follow the parts.
    colours = [bytes.fromhex(entry["colour"][1:]) for entry in report["labels"]]
    expected = np.concatenate([np.tile(np.frombuffer(c, np.uint8), (m.n_points, 1)) for c, m in zip(colours, own)])
    assert np.array_equal(ply.point_data["RGBA"], expected), f"{name}: PLY vertex colours"
    groups = np.asarray(obj.cell_data["GroupIds"]).astype(int)
    assert np.array_equal(groups, np.repeat(np.arange(len(own)), [m.n_cells for m in own])), f"{name}: OBJ groups"
    # VTK numbers the materials its own way: one material per group, each group its own.
    names = {str(n) for n in obj.field_data["MaterialNames"]} - {"NO_MATERIAL"}
    words = ["_".join((entry["name"] or f"label_{entry['label']}").split()) for entry in report["labels"]]
    assert names == set(words), (name, names, words)
    materials = np.asarray(obj.cell_data["MaterialIds"])
    ids = [np.unique(materials[groups == k]) for k in range(len(own))]
    assert all(len(i) == 1 for i in ids) and len({int(i[0]) for i in ids}) == len(own), (name, ids)
    library = pathlib.Path(str(folder) + ".mtl").read_text().split("newmtl ")[1:]
    for k, (word, mesh) in enumerate(zip(words, own)):
        block = next(b for b in library if b.split("\n")[0] == word)
        kd = [float(v) for v in block.split("Kd ")[1].split("\n")[0].split()]
        assert np.allclose(kd, np.frombuffer(colours[k], np.uint8)[:3] / 255, atol=5e-5), (word, kd)
        assert mesh.n_open_edges == 0 and mesh.is_manifold, f"{name} {word}: not closed and manifold"
    print(f"ok {name}: {len(own)} parts in one PLY (vertex colours) and one OBJ (groups, materials), each its label's file")


def check_preview(name, binary, args, picture, radius_mm, schema):
    """Runs mcube with --preview and reads the picture back with Pillow: its size, mode and
    text as the report says, and (given a radius) in each of its three views a disc of the
    ball's radius at the report's scale (area within 2 %, width and height within 2 pixels)."""
    report_path = picture.with_suffix(".json")
    done = subprocess.run([binary, *args, "--preview", str(picture), "--report", str(report_path)],
                          capture_output=True, text=True)
    assert done.returncode == 0, f"{name}: exit {done.returncode}: {done.stderr}"
    report = json.loads(report_path.read_text())
    jsonschema.validate(report, schema)
    stated = report["preview"]
    image = Image.open(picture)
    image.load()
    assert image.format == "PNG" and image.mode == "RGB", (image.format, image.mode)
    assert image.size == (stated["width"], stated["height"]), (image.size, stated)
    assert stated["bytes"] == picture.stat().st_size
    assert image.text["Software"].startswith("mcube "), image.text
    assert image.text["Title"].endswith(pathlib.Path(args[args.index("-o") + 1]).name), image.text
    pixels = np.asarray(image).astype(int)
    grey = (pixels[..., 0] == pixels[..., 1]) & (pixels[..., 1] == pixels[..., 2])
    scale = stated["pixels_per_unit"]
    if radius_mm is None:
        print(f"ok {name}: {image.size[0]}x{image.size[1]} PNG")
        return report
    third = image.size[0] // 3
    want = np.pi * (radius_mm * scale) ** 2
    for k, view in enumerate(["anterior", "left", "superior"]):
        covered = ~grey[:, k * third:(k + 1) * third]
        rows, cols = np.nonzero(covered)
        area = covered.sum()
        assert abs(area - want) < 0.02 * want, f"{name}, {view}: {area} pixels covered, a disc of {want:.0f}"
        for extent in (rows.max() - rows.min() + 1, cols.max() - cols.min() + 1):
            assert abs(extent - 2 * radius_mm * scale) <= 2, f"{name}, {view}: {extent} pixels across"
    print(f"ok {name}: {image.size[0]}x{image.size[1]} PNG, three discs of {radius_mm} mm at {scale:.2f} px/mm")
    return report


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

        check_preview("int16 ball, preview", binary, [str(tmp / "ball.raw"), *raw, "--iso", "0", "-o", str(tmp / "p.stl")],
                      tmp / "ball.png", 18.0, SCHEMA)

        formats = {"stl": [], "ascii.stl": ["--ascii"], "ply": [], "ascii.ply": ["--ascii"], "obj": []}
        for name, extra in formats.items():
            out = tmp / f"ball.{name}"
            check(f"int16 ball as {name}", binary, [str(tmp / "ball.raw"), *raw, "--iso", "0", *extra], out, components=1)

        # Integer data where many samples equal the iso value exactly.
        ties = ((x.astype(int) + 2 * y.astype(int) + 3 * z.astype(int)) % 4).astype("<i2")
        write_raw(tmp / "ties.raw", ties)
        check("tie-heavy levels", binary, [str(tmp / "ties.raw"), *raw, "--iso", "1"], tmp / "ties.stl")

        g = np.mgrid[0:40, 0:40, 0:40].astype(np.float64) * (2 * np.pi / 13.0)
        gyroid = (np.sin(g[2]) * np.cos(g[1]) + np.sin(g[1]) * np.cos(g[0]) + np.sin(g[0]) * np.cos(g[2])).astype("<f4")
        write_raw(tmp / "gyroid.raw", gyroid)
        gy = ["--dims", "40,40,40", "--dtype", "f32", "--spacing", "0.5,0.5,0.5"]
        check("float32 gyroid", binary, [str(tmp / "gyroid.raw"), *gy, "--iso", "0"], tmp / "gyroid.stl")
        # Print preparation: smoothing and decimation keep the gyroid's topology as pyvista
        # sees it.
        prepared = [*gy, "--iso", "0", "--smooth", "10", "--decimate", "0.2", "--max-error-mm", "0.1"]
        check("float32 gyroid, smoothed and decimated", binary, [str(tmp / "gyroid.raw"), *prepared], tmp / "gyroid.ply")

        # The reports of an estimate and of failed runs validate too, and say what happened.
        est = tmp / "estimate.json"
        done = subprocess.run([binary, str(tmp / "ball.raw"), *raw, "--iso", "0", "--estimate", "--report", str(est)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        report = json.loads(est.read_text())
        jsonschema.validate(report, SCHEMA)
        assert report["output"] is None and len(report["estimate"]) == 7, report["estimate"]
        failures = [
            ("iso above the data", ["--iso", "5000"], 5, "no surface", "extract"),
            ("missing output folder", ["--iso", "0", "-o", str(tmp / "none" / "b.stl")], 4, "output", "start"),
        ]
        for name, extra, code, kind, stage in failures:
            out = tmp / "failed.json"
            args = [str(tmp / "ball.raw"), *raw, *extra, "--report", str(out)]
            if "-o" not in extra:
                args += ["-o", str(tmp / "never.stl")]
            done = subprocess.run([binary, *args], capture_output=True, text=True)
            assert done.returncode == code, f"{name}: exit {done.returncode}: {done.stderr}"
            report = json.loads(out.read_text())
            jsonschema.validate(report, FAILED_SCHEMA)
            assert (report["status"], report["error"]["kind"], report["error"]["stage"]) == ("failed", kind, stage), report["error"]
            assert not (tmp / "never.stl").exists()
            print(f"ok failed run, {name}: exit {code}, report says {kind} in {stage}")

        # A label map: three touching boxes (x fastest), meshed per label.
        labels = np.zeros((70, 40, 70), "<u2")
        labels[3:33, 3:37, 3:33] = 1
        labels[3:33, 3:37, 33:66] = 2
        labels[33:66, 3:37, 3:66] = 3
        write_raw(tmp / "labels.raw", labels)
        counts = {k: int((labels == k).sum()) for k in (1, 2, 3)}
        lab = [str(tmp / "labels.raw"), "--dims", "70,40,70", "--dtype", "u16", "--spacing", "0.6,0.8,1.2", "--labels"]
        check_labels("three touching labels", binary, lab, tmp / "labels", 0.6 * 0.8 * 1.2, counts)
        (tmp / "names.txt").write_text("1 left_box 10 20 30\n3 far box\n")
        check_label_parts("three touching labels, one file", binary, [*lab, "--label-names", str(tmp / "names.txt")],
                          tmp / "parts")
        check_preview("three touching labels, preview", binary, [*lab, "-o", str(tmp / "parts.3mf"), "--preview-size", "600x300"],
                      tmp / "parts.png", None, LABELS_SCHEMA)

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
        cthead = TESTDATA / "stanford-cthead/CThead"
        if cthead.exists():
            stack = ["--dims", "256,256", "--dtype", "i16", "--endian", "big", "--spacing", "1,1,2", "--iso", "1150"]
            check("CThead raw slices", binary, [str(cthead), *stack], tmp / "cthead.stl")
        ge = TESTDATA / "dcm_qa_ct/In/GE"
        if ge.exists():
            check("GE head, --preset print", binary, [str(ge), "--iso", "300", "--preset", "print"], tmp / "print.stl", components=1)
    print("pyvista validation: all passed")


if __name__ == "__main__":
    main()
