"""Self-intersections: `mcube --check-intersections` against PyMeshLab on the same meshes.

For each case (the CT phantom cut to 128 slices, 2.26 M triangles, and the GE head CT of
../shared/testdata, 1.03 M triangles, as extracted and after the stages given), runs the
whole command twice as fresh processes, without and with `--check-intersections`
(`-o OUT.stl --report R.json -q`; "print's" stages are those of `--preset print` without
its `--strict`, which would keep no file to compare), and prints: the whole-process times, the extract stage's
time, the smooth and decimate stages' times of both runs and the check's time (from the
reports), the pairs and triangles mcube reports, and what PyMeshLab's
`compute_selection_by_self_intersections_per_face` selects on the STL mcube wrote (after
merging the STL's repeated vertices), with its time, and on the STL of the run without
the check (whose smoothing and decimation are not guarded against crossings). PyMeshLab counts triangles, not
pairs; it ignores triangles that share an edge (a fold over a shared edge is not seen there).

Usage: .venv/bin/python benches/intersections.py [--mcube target/release/mcube] [--runs 2]
Needs pymeshlab (tests/requirements.txt). docs/benchmarks.md ("Self-intersections")
records a run.
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
GE = ROOT.parent / "shared" / "testdata" / "dcm_qa_ct" / "In" / "GE"


def run(mcube, args, out, report):
    started = time.perf_counter()
    done = subprocess.run([str(mcube), *args, "-o", str(out), "--report", str(report), "-q"],
                          capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode not in (0, 3):
        sys.exit(f"mcube failed ({done.returncode}): {done.stderr}")
    return seconds, json.loads(report.read_text())


def meshlab(path):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    ms.meshing_remove_duplicate_vertices()
    started = time.perf_counter()
    ms.compute_selection_by_self_intersections_per_face()
    return ms.current_mesh().selected_face_number(), time.perf_counter() - started


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--mcube", default=str(ROOT / "target" / "release" / "mcube"))
    parser.add_argument("--runs", type=int, default=2)
    options = parser.parse_args()
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    raw = out / "ct128.raw"
    if not raw.exists():
        sys.path.insert(0, str(ROOT / "benches"))
        import compare

        compare.ct_phantom(raw, nz=128)
    phantom = [str(raw), "--dims", "512,512,128", "--dtype", "i16", "--spacing", "0.7,0.7,1", "--iso", "300"]
    # --preset print's stages without its --strict (which would keep no file to compare).
    print_stages = ["--keep-largest", "--drop-inner", "--smooth", "20", "--max-error-mm", "0.1"]
    cases = [("phantom", phantom, []), ("phantom", phantom, ["--decimate", "0.1"]),
             ("phantom", phantom, print_stages)]
    if GE.exists():
        head = [str(GE), "--iso", "300"]
        cases += [("GE head", head, []), ("GE head", head, ["--smooth", "20"]),
                  ("GE head", head, print_stages)]
    else:
        print(f"GE head skipped: {GE} is absent")
    print("| mesh | stages | triangles | run s, without / with | extract s | smooth s, without / with | "
          "decimate s, without / with | check s | mcube pairs | mcube triangles | PyMeshLab triangles | "
          "PyMeshLab s | PyMeshLab triangles, without |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for name, base, stages in cases:
            for _ in range(options.runs):
                plain, unchecked = run(options.mcube, base + stages, tmp / "a.stl", tmp / "a.json")
                checked, report = run(options.mcube, base + stages + ["--check-intersections"],
                                      tmp / "b.stl", tmp / "b.json")
                stage_seconds = {s["name"]: s["seconds"] for s in report["stages"]}
                unchecked_seconds = {s["name"]: s["seconds"] for s in unchecked["stages"]}
                found = report["mesh"]["checks"]["intersections"]
                selected, lab_seconds = meshlab(tmp / "b.stl")
                selected_unchecked, _ = meshlab(tmp / "a.stl")

                def both(stage):
                    if stage not in stage_seconds:
                        return "-"
                    return f"{unchecked_seconds[stage]:.2f} / {stage_seconds[stage]:.2f}"
                label = "print's" if stages == print_stages else " ".join(stages) or "none"
                print(f"| {name} | {label} | {report['mesh']['triangles']} | "
                      f"{plain:.2f} / {checked:.2f} | {stage_seconds['extract']:.3f} | {both('smooth')} | "
                      f"{both('decimate')} | {found['seconds']:.3f} | {found['pairs']} | {found['triangles']} | "
                      f"{selected} | {lab_seconds:.2f} | {selected_unchecked} |")


if __name__ == "__main__":
    main()
