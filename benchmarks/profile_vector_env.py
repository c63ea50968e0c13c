"""Where the native vector env's step spends its CPU time, by compiled function (Linux).

    .venv/bin/python benchmarks/profile_vector_env.py              # K = 32, 15 s of samples
    .venv/bin/python benchmarks/profile_vector_env.py --k 128 --seconds 30 --top 40

The scenario of ``bench_vector_env.py`` (the paper world, FastSLAM 2.0 + GRR, N = 50, the
recorded autopilot lap replayed in every sub-env, autoreset): a child process warms the
kernels, then steps the vector env in a loop. ``perf record`` samples the child's
instruction pointer at ``--freq`` Hz for ``--seconds``; ``gdb``, attached to the still-running
child, names every sampled address. ``perf`` alone cannot: numba's functions are compiled in
memory and have no symbol file, but numba registers them with gdb's JIT interface. Printed:
each function's share of the samples (the C library's ``atan2``, numba's ``NRT_incref`` /
``NRT_decref`` reference counts and the interpreter appear by name too).

Round 16 found with it that 20.6% of the K = 32 step was ``NRT_incref`` / ``NRT_decref``, the
atomic reference counts numba performs for every array argument of a call
(``docs/vector_env.md``, Throughput). Needs ``perf`` and ``gdb`` on the PATH and permission to
attach to a child process (``ptrace``); it exits with a message naming what is missing.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = """
import os, sys, numpy as np
parent = os.getppid()
sys.path.insert(0, {bench!r})
from bench_vector_env import record_actions
from grr_env.vector_env import GRRSlamVectorEnv
k = {k}
acts = record_actions(400, seed=0)
venv = GRRSlamVectorEnv(num_envs=k, filter="fastslam2", resampler="grr", n_particles=50)
venv.reset(seed=0)
batch = np.repeat(acts[:, None, :], k, axis=1)
for a in batch:
    venv.step(a)
print("ready", flush=True)
while os.getppid() == parent:  # stop if the profiler is gone
    for a in batch:
        venv.step(a)
"""

_RESOLVER = """
import collections, re, gdb
if gdb.selected_inferior().pid == 0:  # not attached: write nothing
    raise SystemExit(0)
counts = collections.Counter()
for line in open({ips!r}):
    line = line.strip()
    if line:
        counts[int(line, 16)] += 1
names = collections.Counter()
for ip, c in counts.items():
    try:
        sym = gdb.execute("info symbol %d" % ip, to_string=True).strip()
    except gdb.error:
        sym = "?"
    name = sym.split(" in section")[0].rsplit(" + ", 1)[0]
    name = re.sub(r"\\[abi:[^\\]]*\\]", "", name).split("(")[0]
    if name.startswith("No symbol matches"):
        name = "?"
    names[name] += c
with open({out!r}, "w") as f:
    for name, c in names.items():
        f.write("%d\\t%s\\n" % (c, name))
"""


def _require(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        sys.exit(f"profile_vector_env: '{tool}' is not on the PATH (it needs perf and gdb)")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--k", type=int, default=32, help="sub-envs (default 32)")
    ap.add_argument("--seconds", type=float, default=15.0, help="sampling time [s]")
    ap.add_argument("--freq", type=int, default=2000, help="samples per second")
    ap.add_argument("--top", type=int, default=25, help="functions to print")
    args = ap.parse_args()
    if args.k < 1 or args.seconds <= 0 or args.freq < 1 or args.top < 1:
        sys.exit("profile_vector_env: --k, --seconds, --freq and --top must be positive")
    perf, gdb = _require("perf"), _require("gdb")
    bench = str(Path(__file__).resolve().parent)
    with tempfile.TemporaryDirectory() as tmp:
        child = subprocess.Popen(
            [sys.executable, "-c", _CHILD.format(bench=bench, k=args.k)],
            stdout=subprocess.PIPE, text=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        )
        try:
            assert child.stdout is not None
            if child.stdout.readline().strip() != "ready":
                sys.exit("profile_vector_env: the child process failed before it was ready")
            data, ips, out = (os.path.join(tmp, n) for n in ("perf.data", "ips.txt", "names"))
            rec = subprocess.run(
                [perf, "record", "-q", "-F", str(args.freq), "-p", str(child.pid), "-o", data,
                 "--", "sleep", str(args.seconds)],
                stderr=subprocess.PIPE, text=True,
            )
            if rec.returncode != 0:
                sys.exit(f"profile_vector_env: perf record failed: {rec.stderr.strip()}")
            with open(ips, "w") as f:
                got = subprocess.run([perf, "script", "-i", data, "-F", "ip"], stdout=f,
                                     stderr=subprocess.PIPE, text=True)
            if got.returncode != 0:
                sys.exit(f"profile_vector_env: perf script failed: {got.stderr.strip()}")
            script = os.path.join(tmp, "resolve.py")
            Path(script).write_text(_RESOLVER.format(ips=ips, out=out))
            t0 = time.perf_counter()
            subprocess.run([gdb, "-p", str(child.pid), "-batch", "-x", script],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            if not os.path.exists(out):
                sys.exit("profile_vector_env: gdb could not attach to the child process "
                         "(ptrace permission? see /proc/sys/kernel/yama/ptrace_scope)")
            names: collections.Counter[str] = collections.Counter()
            for line in Path(out).read_text().splitlines():
                c, name = line.split("\t", 1)
                names[name] += int(c)
        finally:
            child.kill()
            child.wait()
    total = sum(names.values())
    if total == 0:
        sys.exit("profile_vector_env: perf recorded no samples of the child process")
    nrt = sum(c for n, c in names.items() if re.fullmatch(r"NRT_(incref|decref)", n))
    print(f"K = {args.k}: {total:,} samples over {args.seconds:g} s at {args.freq} Hz "
          f"(symbols resolved in {time.perf_counter() - t0:.0f} s)")
    print(f"numba reference counts (NRT_incref + NRT_decref): {100 * nrt / total:.1f}%")
    for name, c in names.most_common(args.top):
        print(f"  {100 * c / total:6.2f}%  {name}")


if __name__ == "__main__":
    main()
