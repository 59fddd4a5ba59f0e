"""Benchmark of ``imagehead batch`` (issue 16), run on demand (not part of the test suite).

    python tools/bench_batch.py [--size 512] [--output .mp4] [--repeat 3] [--json results.json]

Renders the same 24 short sentences three ways, on the bundled sample face:

- one ``imagehead say`` process per sentence, one after the other (each
  pays the interpreter's and the libraries' start-up; the command's own
  two render threads);
- ``imagehead batch`` with 1 worker, and with 2 workers (one process for
  the whole batch, its workers started once and reusing the loaded face).

Prints jobs per minute for each, and the speed-ups: batch over separate
processes, and 2 workers over 1. Each batch runs in a fresh OUTDIR (no
job skipped) as a real ``imagehead batch`` process, so its figure includes
its own start-up. With ``--repeat``, the three take turns that many times
and each figure is the median (a busy machine's load then falls on all three
alike). The outputs of all three are compared byte for byte.
"""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SENTENCES = [
    "Good morning, how are you?", "Please close the door.", "The train leaves at nine.",
    "Bring me a cup of tea.", "My brother plays the piano.", "We walked along the beach.",
    "Turn left at the bridge.", "She bought a blue umbrella.", "The baby is sleeping now.",
    "Put the map on the table.", "I will call you tomorrow.", "The shop opens at ten.",
    "Bob made a paper boat.", "It might rain this evening.", "Where did you park the car?",
    "The soup is very hot.", "Maybe we can meet on Monday.", "Thank you for your help.",
    "The film starts in five minutes.", "Move the box to the left.", "Fresh bread smells lovely.",
    "Pick up your coat, please.", "The museum was full of people.", "Wait for me by the gate.",
]


def command():
    found = shutil.which("imagehead")
    return [found] if found else [sys.executable, "-m", "imagehead"]


def say_each(outdir, size, suffix):
    start = time.perf_counter()
    for k, text in enumerate(SENTENCES):
        args = [*command(), "-q", "say", text, "-o", str(outdir / f"s{k:02d}{suffix}")]
        if size:
            args += ["--size", str(size)]
        subprocess.run(args, check=True)
    return time.perf_counter() - start


def batch_run(jobs, outdir, workers):
    start = time.perf_counter()
    done = subprocess.run([*command(), "-q", "batch", str(jobs), "-o", str(outdir), "--workers", str(workers)])
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"imagehead batch exited with {done.returncode}; see {outdir / 'report.csv'}")
    return seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=None, help="Output width (default: the face's own, 512).")
    parser.add_argument("--output", default=".mp4", help="Output suffix: .mp4, .json, ...")
    parser.add_argument("--repeat", type=int, default=1, help="Rounds, the three in turn (median of each).")
    parser.add_argument("--json", type=Path, help="Also write the figures here.")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        jobs = work / "jobs.csv"
        with open(jobs, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(["id", "text", "output", "size"])
            for k, text in enumerate(SENTENCES):
                writer.writerow([f"s{k:02d}", text, f"s{k:02d}{args.output}", args.size or ""])
        rounds = {"say": [], "batch1": [], "batch2": []}
        for _ in range(args.repeat):
            for key in rounds:
                shutil.rmtree(work / key, ignore_errors=True)
            (work / "say").mkdir()
            rounds["say"].append(say_each(work / "say", args.size, args.output))
            for workers in (1, 2):
                rounds[f"batch{workers}"].append(batch_run(jobs, work / f"batch{workers}", workers))
        times = {key: statistics.median(values) for key, values in rounds.items()}
        same = all((work / "say" / name).read_bytes() == (work / f"batch{w}" / name).read_bytes()
                   for w in (1, 2) for name in os.listdir(work / "say"))
        per_minute = {key: 60 * len(SENTENCES) / seconds for key, seconds in times.items()}
        print(f"{len(SENTENCES)} sentences -> {args.output} at {args.size or 'the face size'}, "
              f"{os.cpu_count()} cores, median of {args.repeat} round(s)")
        labels = {"say": "one 'imagehead say' process each", "batch1": "imagehead batch, 1 worker",
                  "batch2": "imagehead batch, 2 workers"}
        for key, label in labels.items():
            print(f"  {label:36s} {times[key]:7.1f} s  {per_minute[key]:7.1f} jobs/min")
        speedups = {"batch1_over_say": times["say"] / times["batch1"],
                    "batch2_over_say": times["say"] / times["batch2"],
                    "batch2_over_batch1": times["batch1"] / times["batch2"]}
        print(f"  speed-up: 1 worker {speedups['batch1_over_say']:.2f}x, 2 workers "
              f"{speedups['batch2_over_say']:.2f}x over separate processes; 2 workers over 1: "
              f"{speedups['batch2_over_batch1']:.2f}x")
        print(f"  outputs byte-identical across the three: {same}")
        if args.json:
            args.json.write_text(json.dumps({"seconds": times, "rounds": rounds, "jobs_per_minute": per_minute,
                                             "speedup": speedups,
                                             "identical": same, "size": args.size, "output": args.output,
                                             "cores": os.cpu_count()}, indent=2) + "\n")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
