"""Overhead of the Python package over the CLI (not a timed test; prints figures).

1. ``run``: trials per minute of ``grasp_testbed.run`` against ``grasp-testbed run`` on the
   same scenario, seed and perception (wall time of the whole call, scene building included;
   alternating, median of ``--reps``). Target: at most 5 % overhead.
2. ``estimate`` on numpy masks: wall time per call from Python against the Rust-side time of
   the same call (``Estimate.timings["total_s"]``), so the difference is exactly what Python
   adds (argument conversion, mask copy, GIL release, result objects). Target: at most 0.5 ms.
   ``grasp-testbed bench estimate`` is run too, for its own figures.

Usage: python python/bench.py [--cli target/release/grasp-testbed] [--trials 3] [--reps 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Run as `python python/bench.py`: import the installed package, not the source folder beside
# this script (it has no compiled extension).
_HERE = Path(__file__).resolve().parent
sys.path = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import grasp_testbed as gt  # noqa: E402

ROOT = _HERE.parent


def bench_run(cli: Path, trials: int, reps: int, perception: str, objects: list) -> None:
    scenario_path = ROOT / "scenarios" / "paper.toml"
    overrides = {"objects": objects}
    scenario = gt.Scenario.load(scenario_path, overrides)
    n = len(objects) * trials
    sets = ["--set", "objects=[" + ",".join(f'"{o}"' for o in objects) + "]"]
    cli_times, py_times = [], []
    # Warm the template cache and the page cache once.
    gt.run(scenario, trials=1, perception=perception, seed=1)
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            subprocess.run(
                [str(cli), "run", str(scenario_path), *sets, "--trials", str(trials), "--perception", perception,
                 "--seed", "1", "--out", d, "--overwrite", "--quiet"],
                check=True,
                capture_output=True,
                cwd=ROOT,
            )
            cli_times.append(time.perf_counter() - t)
        t = time.perf_counter()
        gt.run(scenario, trials=trials, perception=perception, seed=1)
        py_times.append(time.perf_counter() - t)
    c, p = statistics.median(cli_times), statistics.median(py_times)
    print(f"run: {n} trials ({', '.join(objects)} × {trials}, {perception}), median of {reps}, {os.cpu_count()} cores")
    print(f"  CLI    {c:7.2f} s  {60 * n / c:7.1f} trials/min")
    print(f"  Python {p:7.2f} s  {60 * n / p:7.1f} trials/min")
    print(f"  overhead {100 * (p - c) / c:+.1f} %  (target ≤ 5 %)")


def bench_estimate(reps: int) -> None:
    scenario = gt.Scenario.load(ROOT / "scenarios" / "paper.toml")
    print(f"estimate: refined, 2 cameras, 1024×736 numpy bool masks, median over {reps} calls × 5 placements")
    print(f"  {'object':<8} {'Python wall':>12} {'Rust inside':>12} {'overhead':>10}")
    worst = 0.0
    for obj in scenario.objects:
        sim = gt.Sim(scenario, object=obj)
        model = sim.model
        cams = sim.cameras
        walls, insides = [], []
        for seed in range(5):
            sim.reset(seed)
            masks = [sim.object_mask(c) for c in range(2)]
            gt.estimate(masks, cams, model)  # templates built or loaded once per model
            for _ in range(reps):
                t = time.perf_counter()
                e = gt.estimate(masks, cams, model)
                walls.append(time.perf_counter() - t)
                insides.append(e.timings["total_s"])
        w, i = statistics.median(walls), statistics.median(insides)
        over = statistics.median([a - b for a, b in zip(walls, insides)])
        worst = max(worst, over)
        print(f"  {obj:<8} {1e3 * w:9.2f} ms {1e3 * i:9.2f} ms {1e3 * over:7.3f} ms")
    print(f"  worst overhead {1e3 * worst:.3f} ms per call (target ≤ 0.5 ms)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", type=Path, default=ROOT / "target" / "release" / "grasp-testbed")
    ap.add_argument("--trials", type=int, default=3, help="trials per object for the run benchmark")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--perception", default="estimated", choices=["estimated", "oracle"])
    ap.add_argument("--objects", default="box,bottle,cup")
    ap.add_argument("--skip-rust-bench", action="store_true", help="do not run `grasp-testbed bench estimate`")
    args = ap.parse_args()
    if not args.cli.exists():
        print(f"{args.cli}: build the CLI first (cargo build --release)", file=sys.stderr)
        return 2
    bench_run(args.cli, args.trials, args.reps, args.perception, args.objects.split(","))
    print()
    bench_estimate(max(5, args.reps * 4))
    if not args.skip_rust_bench:
        print()
        print("Rust: grasp-testbed bench estimate")
        out = subprocess.run([str(args.cli), "bench", "estimate"], cwd=ROOT, capture_output=True, text=True)
        print(out.stdout.rstrip() or out.stderr.rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
