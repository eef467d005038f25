"""Validate mcube's GLB output with Khronos' glTF validator and read it back by hand.

For each case the script runs the mcube binary to a GLB and to binary PLY (the same options;
for labels, a folder of PLY files, one per label), and asserts:
- Khronos' glTF validator (npm gltf-validator, run by node through tests/gltf_validate.js)
  finds no error, no warning, no info and no hint;
- the GLB, parsed here from its chunks, has a node and mesh per part named as the part, and
  each part's POSITION is the PLY's positions taken to glTF's frame (LPS (x, y, z) to
  (x, z, -y) / 1000 in f32, docs/coordinates.md) to the bit, with the accessor's min and max
  those of the data, its indices the PLY's triangles, its NORMAL the PLY's normals rotated
  (to 1e-6) when asked, and its material's base colour the part's colour taken from sRGB to
  linear.
Usage: python tests/validate_glb.py path/to/mcube
A real scan and a Slicer segmentation from ../shared/testdata are used when present and
skipped with a message when not.
"""

import json
import pathlib
import struct
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
TESTDATA = ROOT.parent / "shared" / "testdata"


def run(binary, args):
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise AssertionError(f"mcube {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")


def validate(paths):
    done = subprocess.run(["node", str(ROOT / "tests" / "gltf_validate.js"), *map(str, paths)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    for line in done.stdout.splitlines():
        r = json.loads(line)
        counts = (r["errors"], r["warnings"], r["infos"], r["hints"])
        assert counts == (0, 0, 0, 0), f"{r['file']}: {counts} {r['messages']}"


def read_ply(path):
    """Positions, normals (or None) and triangles of a binary PLY as mcube writes it."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    vertices = int(next(l for l in header if l.startswith("element vertex")).split()[2])
    faces = int(next(l for l in header if l.startswith("element face")).split()[2])
    normals = "property float nx" in header
    width = 6 if normals else 3
    records = np.frombuffer(data, dtype="<f4", count=width * vertices, offset=end).reshape(-1, width)
    face = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    tris = np.frombuffer(data, dtype=face, count=faces, offset=end + 4 * width * vertices)["v"]
    return records[:, :3], (records[:, 3:] if normals else None), tris


def read_glb(path):
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data)), (magic, version, length, len(data))
    json_len, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON" and json_len % 4 == 0
    doc = json.loads(data[20:20 + json_len])
    at = 20 + json_len
    binary = b""
    if at < len(data):
        bin_len, kind = struct.unpack_from("<I4s", data, at)
        assert kind == b"BIN\0" and at + 8 + bin_len == len(data)
        binary = data[at + 8:]
    return doc, binary


def accessor(doc, binary, index):
    a = doc["accessors"][index]
    view = doc["bufferViews"][a["bufferView"]]
    dtype = {5126: "<f4", 5125: "<u4"}[a["componentType"]]
    width = {"VEC3": 3, "SCALAR": 1}[a["type"]]
    values = np.frombuffer(binary, dtype=dtype, count=a["count"] * width, offset=view["byteOffset"])
    return a, values.reshape(-1, 3)


def to_gltf(positions_lps):
    m = np.float32(0.001)
    x, y, z = positions_lps[:, 0], positions_lps[:, 1], positions_lps[:, 2]
    return np.stack([m * x, m * z, -(m * y)], axis=1)


def linear(c):
    c = c / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def check_part(name, doc, binary, node, ply, colour=None, frame="lps"):
    positions, normals, triangles = read_ply(ply)
    if frame == "ras":
        positions = positions * np.array([-1, -1, 1], dtype=np.float32)
        if normals is not None:
            normals = normals * np.array([-1, -1, 1], dtype=np.float32)
    mesh = doc["meshes"][node["mesh"]]
    assert mesh["name"] == node["name"]
    (primitive,) = mesh["primitives"]
    assert primitive["mode"] == 4
    a, got = accessor(doc, binary, primitive["attributes"]["POSITION"])
    expected = to_gltf(positions)
    assert np.array_equal(got, expected), f"{name}: positions differ from the PLY's in glTF's frame"
    assert a["min"] == expected.min(axis=0).astype(float).tolist() and a["max"] == expected.max(axis=0).astype(float).tolist()
    _, indices = accessor(doc, binary, primitive["indices"])
    assert np.array_equal(indices.astype(np.int64), triangles.astype(np.int64)), f"{name}: triangles differ"
    if normals is not None:
        _, n = accessor(doc, binary, primitive["attributes"]["NORMAL"])
        rotated = np.stack([normals[:, 0], normals[:, 2], -normals[:, 1]], axis=1)
        assert np.abs(n - rotated).max() < 1e-6, f"{name}: normals differ"
    else:
        assert "NORMAL" not in primitive["attributes"]
    if colour is None:
        assert "material" not in primitive, f"{name}: an uncoloured part has a material"
    else:
        rgba = bytes.fromhex(colour[1:])
        factor = doc["materials"][primitive["material"]]["pbrMetallicRoughness"]["baseColorFactor"]
        expected = [linear(c) for c in rgba[:3]] + [rgba[3] / 255.0]
        assert np.allclose(factor, expected, atol=1e-12), (factor, expected)
    return len(triangles)


def check(name, binary, args, folder, frame="lps"):
    glb, ply = folder / f"{name}.glb", folder / f"{name}.ply"
    run(binary, [*args, "-q", "-o", str(glb)])
    run(binary, [*args, "-q", "-o", str(ply)])
    validate([glb])
    doc, data = read_glb(glb)
    assert doc["asset"]["extras"]["mcube:frame"].startswith(f"SPACE={frame.upper()} UNITS=mm"), doc["asset"]
    if "nodes" not in doc:
        print(f"glb {name}: empty scene, valid")
        return
    (node,) = doc["nodes"]
    assert node["name"] == "mesh"
    n = check_part(name, doc, data, node, ply, frame=frame)
    print(f"glb {name}: {n} triangles, valid, the PLY's mesh in glTF's frame")


def check_labels(name, binary, args, folder):
    glb, per_label, report = folder / f"{name}.glb", folder / f"{name}-labels", folder / f"{name}.json"
    run(binary, [*args, "--labels", "-q", "-o", str(glb), "--report", str(report)])
    run(binary, [*args, "--labels", "-q", "-o", str(per_label), "--format", "ply", "--report", str(report) + ".ply"])
    validate([glb])
    labels = [l for l in json.loads(report.read_text())["labels"] if l["kept"]]
    files = {l["label"]: l["path"] for l in json.loads(pathlib.Path(str(report) + ".ply").read_text())["labels"]}
    doc, data = read_glb(glb)
    assert len(doc["nodes"]) == len(labels) and doc["scenes"][0]["nodes"] == list(range(len(labels)))
    for node, label in zip(doc["nodes"], labels):
        assert node["name"] == (label["name"] if label["name"] is not None else f"label_{label['label']}")
        check_part(f"{name} {node['name']}", doc, data, node, pathlib.Path(files[label["label"]]), label["colour"])
    print(f"glb {name}: {len(labels)} named, coloured parts, valid, each its label's own file")


def check_kept_parts(name, binary, args, folder):
    """--keep-largest 2: a node per kept part, named, coloured and counted as the report says,
    together the STL's triangles."""
    glb, stl, report = folder / f"{name}.glb", folder / f"{name}.stl", folder / f"{name}.json"
    run(binary, [*args, "--keep-largest", "2", "-q", "-o", str(glb), "--report", str(report)])
    run(binary, [*args, "--keep-largest", "2", "-q", "-o", str(stl)])
    validate([glb])
    parts = json.loads(report.read_text())["output"]["parts"]
    doc, data = read_glb(glb)
    assert [n["name"] for n in doc["nodes"]] == [p["name"] for p in parts] == ["part 1", "part 2"], doc["nodes"]
    for node, part in zip(doc["nodes"], parts):
        (primitive,) = doc["meshes"][node["mesh"]]["primitives"]
        _, indices = accessor(doc, data, primitive["indices"])
        a, _ = accessor(doc, data, primitive["attributes"]["POSITION"])
        assert (len(indices), a["count"]) == (part["triangles"], part["vertices"]), (node, part)
        rgba = bytes.fromhex(part["colour"][1:])
        factor = doc["materials"][primitive["material"]]["pbrMetallicRoughness"]["baseColorFactor"]
        assert np.allclose(factor, [linear(c) for c in rgba[:3]] + [rgba[3] / 255.0], atol=1e-12), (factor, part)
    total = int.from_bytes(stl.read_bytes()[80:84], "little")
    assert sum(p["triangles"] for p in parts) == total, (parts, total)
    print(f"glb {name}: {len(parts)} kept parts, named and coloured as the report says, valid")


def write_raw(path, array):
    path.write_bytes(np.ascontiguousarray(array).tobytes())


def main():
    binary = pathlib.Path(sys.argv[1]).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        n = 40
        z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
        ball = 12.0 - np.sqrt((x * 0.8 - 16) ** 2 + (y * 0.9 - 17) ** 2 + (z * 1.1 - 20) ** 2)
        write_raw(folder / "ball.raw", ball.astype("<f4"))
        raw = [str(folder / "ball.raw"), "--dims", f"{n},{n},{n}", "--dtype", "f32", "--spacing", "0.8,0.9,1.1", "--iso", "0"]
        check("ball", binary, raw, folder)
        check("ball, RAS, centred, normals", binary, [*raw, "--frame", "ras", "--center", "--normals"], folder, frame="ras")
        check("empty", binary, [*raw[:-1], "100", "--allow-empty"], folder)
        balls = np.zeros((40, 40, 60), dtype="<i2")
        z3, y3, x3 = np.mgrid[0:40, 0:40, 0:60]
        for cx, r in ((10, 8), (30, 6), (50, 4)):
            balls[(x3 - cx) ** 2 + (y3 - 20) ** 2 + (z3 - 20) ** 2 < r * r] = 1000
        write_raw(folder / "balls.raw", balls)
        check_kept_parts("balls", binary, [str(folder / "balls.raw"), "--dims", "60,40,40", "--dtype", "i16",
                                           "--spacing", "1,1,1", "--iso", "500"], folder)
        labels = np.zeros((30, 34, 38), dtype=np.uint8)
        labels[4:14, 5:20, 6:18] = 1
        labels[14:24, 5:20, 6:18] = 2
        labels[(x[:30, :34, :38] - 28) ** 2 + (y[:30, :34, :38] - 10) ** 2 + (z[:30, :34, :38] - 15) ** 2 < 36] = 7
        write_raw(folder / "labels.raw", labels)
        (folder / "names.txt").write_text("1 femur 230 220 200 255\n7 vessel 200 0 0 128\n")
        check_labels("labels", binary, [str(folder / "labels.raw"), "--dims", "38,34,30", "--dtype", "u8",
                                        "--spacing", "0.5,0.6,0.7", "--label-names", str(folder / "names.txt"),
                                        "--normals"], folder)
        segmentation = TESTDATA / "slicerio/Segmentation.seg.nrrd"
        if segmentation.exists():
            check_labels("segmentation", binary, [str(segmentation)], folder)
        else:
            print(f"skipped: the segmentation case: {segmentation} is absent")
        ge = TESTDATA / "dcm_qa_ct/In/GE"
        if ge.exists():
            check("GE head, --preset print", binary, [str(ge), "--iso", "300", "--preset", "print"], folder)
        else:
            print(f"skipped: the real scan case: {ge} is absent")
    print("GLB validation: all passed")


if __name__ == "__main__":
    main()
