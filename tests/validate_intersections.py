"""Check mcube's self-intersection check (`--check-intersections`) against PyMeshLab.

For each case the script runs the mcube binary with `--check-intersections --report`, reads
the STL it wrote with PyMeshLab (the VCG library's `compute_selection_by_self_intersections_
per_face`, after merging the STL's repeated vertices) and asserts:
- the report is valid against docs/report.schema.json;
- PyMeshLab selects as many triangles as the report counts in crossing pairs;
- every triangle of the pairs the report locates is among those PyMeshLab selects, unless
  the two share an edge (VCG does not test triangles that share an edge);
- a crossing is a defect: exit 3, and the report's checks do not pass.
Cases: a clean ball (none), and, when ../shared/testdata is present, the GE head CT as
extracted (none: the extractor untangles the cells that would fold), smoothed and decimated
to 10 % (guarded by the check: none); skipped with a message when it is not. Since mcube's
checked meshes have no crossing left, one unchecked mesh stands for a case with some: the
GE head smoothed without the check, whose crossings PyMeshLab must select as mcube's
library counts them on the same file (4 triangles in 3 pairs; tests/gate.rs asserts that
count). (On the label meshes of the Slicer segmentation PyMeshLab
selects fewer: it misses crossings of triangles that share one corner, such as an edge of
one piercing the other, which exact rational arithmetic confirms; docs/print.md.)

Usage: python tests/validate_intersections.py path/to/mcube
"""

import json
import pathlib
import subprocess
import sys
import tempfile

import jsonschema
import numpy as np
import pymeshlab

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTDATA = ROOT.parent / "shared" / "testdata"


def ball(path, n=40):
    z, y, x = np.mgrid[0:n, 0:n, 0:n]
    r = np.sqrt((x - n / 2 + 0.3) ** 2 + (y - n / 2 + 0.1) ** 2 + (z - n / 2) ** 2)
    (1000.0 - 100.0 * r).astype("<i2").tofile(path)
    return [str(path), "--dims", f"{n},{n},{n}", "--dtype", "i16", "--spacing", "0.8,0.8,1", "--iso", "0"]


def check(binary, name, args, tmp, schema):
    out, report = tmp / "m.stl", tmp / "r.json"
    done = subprocess.run([binary, *args, "--check-intersections", "-o", str(out), "--report", str(report), "-q"],
                          capture_output=True, text=True)
    doc = json.loads(report.read_text())
    jsonschema.validate(doc, schema)
    found = doc["mesh"]["checks"]["intersections"]
    expected_code = 3 if found["pairs"] else 0
    assert done.returncode == expected_code, f"{name}: exit {done.returncode}, {done.stderr}"
    assert doc["mesh"]["checks"]["passed"] == (found["pairs"] == 0), name
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out))
    ms.meshing_remove_duplicate_vertices()
    mesh = ms.current_mesh()
    assert mesh.face_number() == doc["mesh"]["triangles"], name
    ms.compute_selection_by_self_intersections_per_face()
    selected = mesh.face_selection_array()
    faces = mesh.face_matrix()
    assert int(selected.sum()) == found["triangles"], f"{name}: PyMeshLab {int(selected.sum())}, mcube {found}"
    for located in found["located"]:
        a, b = located["triangles"]
        if len(set(faces[a]) & set(faces[b])) == 2:
            continue
        assert selected[a] and selected[b], f"{name}: {located} not selected by PyMeshLab"
    print(f"{name}: {found['pairs']} pairs, {found['triangles']} triangles, as PyMeshLab")


def check_unguarded(binary, name, args, tmp, expected):
    out = tmp / "u.stl"
    done = subprocess.run([binary, *args, "-o", str(out), "-q"], capture_output=True, text=True)
    assert done.returncode == 0, f"{name}: exit {done.returncode}, {done.stderr}"
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out))
    ms.meshing_remove_duplicate_vertices()
    ms.compute_selection_by_self_intersections_per_face()
    selected = int(ms.current_mesh().face_selection_array().sum())
    assert selected == expected, f"{name}: PyMeshLab {selected}, mcube's library {expected}"
    print(f"{name}: {selected} triangles in crossings, as mcube's library counts them")


def main():
    binary = sys.argv[1]
    schema = json.loads((ROOT / "docs" / "report.schema.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        check(binary, "ball", ball(tmp / "ball.raw"), tmp, schema)
        ge = TESTDATA / "dcm_qa_ct" / "In" / "GE"
        if ge.exists():
            check(binary, "GE head", [str(ge), "--iso", "300"], tmp, schema)
            check(binary, "GE head, smoothed", [str(ge), "--iso", "300", "--smooth", "20"], tmp, schema)
            check_unguarded(binary, "GE head, smoothed without the check",
                            [str(ge), "--iso", "300", "--smooth", "20"], tmp, 4)
            check(binary, "GE head, decimated to 10 %", [str(ge), "--iso", "300", "--decimate", "0.1"], tmp,
                  schema)
        else:
            print(f"skipped the GE head: {ge} is absent")


if __name__ == "__main__":
    main()
