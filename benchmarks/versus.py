"""Speed of this checkout against another commit, side by side: has a change made the master slower?

    .venv/bin/python benchmarks/versus.py REV [--repeats 7] [--core 1]

REV (a commit, branch or tag) is checked out into a temporary git worktree; both checkouts run the
same three measurements — the open-loop chain of the plant FMUs (13 s at 1 ms, Jacobi) recording one
signal and recording everything, and the closed-loop full operation (13 s, RLS controller) — each in
a fresh interpreter pinned to one core, the two contenders alternating, and the medians and their
ratio are printed (and appended to benchmarks/RESULTS.md with --write). It uses only
``cosim.run(...).wall_time``, which every version has.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "open loop, recording cable.f": ("scenarios/open_loop.toml",
                                     {"simulation.stop": 13.0, "simulation.algorithm": "jacobi",
                                      "record.variables": ["cable.f"]}),
    "open loop, recording every input and output": ("scenarios/open_loop.toml",
                                                    {"simulation.stop": 13.0, "simulation.algorithm": "jacobi"}),
    "closed loop, full operation (RLS)": ("scenarios/full_operation.toml", {}),
}
CODE = """
import json, sys, cosim
cases = json.loads(sys.argv[1])
print(json.dumps({name: cosim.run(path, overrides, write_files=False).wall_time
                  for name, (path, overrides) in cases.items()}))
"""


def measure(checkout: Path, core: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(checkout)  # this checkout's cosim, not the installed one
    out = subprocess.check_output(["taskset", "-c", str(core), sys.executable, "-c", CODE, json.dumps(CASES)],
                                  cwd=checkout, env=env, text=True)
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rev", help="the commit to compare against, e.g. HEAD~1")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--core", type=int, default=1, help="the core both contenders are pinned to")
    parser.add_argument("--write", action="store_true", help="append the table to benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    other = Path(tempfile.mkdtemp(prefix="cosim-versus-")) / "checkout"
    subprocess.check_call(["git", "worktree", "add", "--detach", "-q", str(other), args.rev], cwd=ROOT)
    try:
        commit = subprocess.check_output(["git", "rev-parse", "--short", args.rev], cwd=ROOT, text=True).strip()
        head = subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True).strip()
        measure(other, args.core)  # builds its FMUs once, outside the timing
        measure(ROOT, args.core)
        times = {"this": [], "other": []}
        for _ in range(args.repeats):
            times["other"].append(measure(other, args.core))
            times["this"].append(measure(ROOT, args.core))
        lines = [f"## This checkout ({head}, with its working tree) against {args.rev} ({commit})", "",
                 f"Medians of {args.repeats} alternating runs, each a fresh interpreter pinned to core {args.core}; "
                 f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} (`benchmarks/versus.py`).", "",
                 f"| case | {args.rev} [ms] | this [ms] | this / {args.rev} |", "|---|---|---|---|"]
        for name in CASES:
            a = statistics.median(t[name] for t in times["other"])
            b = statistics.median(t[name] for t in times["this"])
            lines.append(f"| {name} | {1e3 * a:.0f} | {1e3 * b:.0f} | {b / a:.3f} |")
        text = "\n".join(lines) + "\n"
        print(text)
        if args.write:
            with open(ROOT / "benchmarks" / "RESULTS.md", "a") as handle:
                handle.write("\n" + text)
    finally:
        subprocess.call(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT)
        shutil.rmtree(other.parent, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
