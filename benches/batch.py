"""Batch runs: `mcube batch --jobs 2` against a shell loop of `mcube` calls and against
`xargs -P 2`, over the same generated patient folders, in one run.

The tree: --patients patient folders written by `benches/make_patients.rs` (tests/patients.rs):
CT series of a ball, 64 x 64 pixels, 64 to 128 slices (the size varies by patient), every
second patient with a second series and a localizer, the last one damaged, and a NIfTI file.
The jobs are the ones `mcube batch --plan` finds (one per study, plus the NIfTI file); the
loop and xargs run exactly those inputs to exactly those outputs:
  batch:  `mcube batch ROOT --iso 0 -o OUT --jobs 2 -q`, one process;
  loop:   `for each job: mcube INPUT --iso 0 -o OUTPUT -q`, one process per job, one after
          the other (each uses both cores inside);
  xargs:  the same commands through `xargs -P 2`, two at a time (each with --threads 1, as
          a user would give them to share the cores);
  resume: `mcube batch` again over the finished batch: nothing to do (the goal is < 1 s).
Each figure is the median wall time of --runs (the output folder emptied before each), the
peak resident memory of the largest process (GNU time's %M), and jobs per second.

Usage: .venv/bin/python benches/batch.py [--patients 200] [--runs 3] [--out bench-out]
Prints a Markdown table; docs/benchmarks.md records a run.
"""

import argparse
import json
import pathlib
import platform
import shutil
import statistics
import subprocess
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def timed(command, **kw):
    """Wall seconds of one command and the peak resident memory (MB) of its largest process
    (GNU time's %M: the maximum over the process and the children it waited for). The exit
    code is not checked: the damaged series fails."""
    record = pathlib.Path(f"/tmp/mcube-batch-bench-{time.time_ns()}")
    started = time.perf_counter()
    subprocess.run(["/usr/bin/time", "-f", "%M", "-o", str(record)] + command,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    seconds = time.perf_counter() - started
    peak = int(record.read_text().split()[-1]) / 1024
    record.unlink()
    return seconds, peak


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--patients", type=int, default=200)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--out", default="bench-out")
    args = parser.parse_args()
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "mcube", "--example", "make_patients"],
                   cwd=ROOT, check=True)
    mcube = str(ROOT / "target/release/mcube")
    out = pathlib.Path(args.out).resolve() / "batch"
    tree = out / "pacs"
    if not tree.exists():
        subprocess.run([str(ROOT / "target/release/examples/make_patients"), str(tree), str(args.patients),
                        "64", "64", "128"], check=True, stdout=subprocess.DEVNULL)
    files = sum(1 for p in tree.rglob("*") if p.is_file())
    plan = json.loads(subprocess.run([mcube, "batch", str(tree), "--iso", "0", "-o", str(out / "m"), "--plan",
                                      "--json"], check=True, capture_output=True).stdout)
    jobs = [(j["input"], j["output"]) for j in plan["jobs"]]
    rows = {}

    def measure(name, prepare, command, **kw):
        times, peak = [], 0.0
        for _ in range(args.runs):
            prepare()
            seconds, mb = timed(command, **kw)
            times.append(seconds)
            peak = max(peak, mb)
        rows[name] = (statistics.median(times), peak)

    def fresh(folder):
        def go():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir(parents=True)
            for _, o in jobs:
                pathlib.Path(o.replace(str(out / "m"), str(folder))).parent.mkdir(parents=True, exist_ok=True)
        return go

    batch_out = out / "m"
    measure("mcube batch --jobs 2", fresh(batch_out),
            [mcube, "batch", str(tree), "--iso", "0", "-o", str(batch_out), "--jobs", "2", "-q"])
    measure("resumed batch (nothing to do)", lambda: None,
            [mcube, "batch", str(tree), "--iso", "0", "-o", str(batch_out), "-q"])
    loop_out = out / "loop"
    script = "\n".join(f"{mcube} '{i}' --iso 0 -o '{o.replace(str(batch_out), str(loop_out))}' -q"
                       for i, o in jobs)
    measure("shell loop of mcube", fresh(loop_out), ["sh", "-c", script])
    xargs_out = out / "xargs"
    lines = "".join(f"{i}\n{o.replace(str(batch_out), str(xargs_out))}\n" for i, o in jobs)
    measure("xargs -P 2 mcube --threads 1", fresh(xargs_out),
            ["xargs", "-P", "2", "-n", "2", "sh", "-c", f"{mcube} \"$0\" --iso 0 -o \"$1\" --threads 1 -q"],
            input=lines.encode())
    cpu = platform.processor() or platform.machine()
    print(f"{len(jobs)} jobs ({args.patients} patients, {files} files), {cpu}, median of {args.runs}\n")
    print("| run | seconds | jobs/s | peak memory of one process |")
    print("|---|---|---|---|")
    for name, (seconds, peak) in rows.items():
        rate = "" if name.startswith("resumed") else f"{len(jobs) / seconds:.1f}"
        print(f"| {name} | {seconds:.2f} | {rate} | {peak:.0f} MB |")


if __name__ == "__main__":
    main()
