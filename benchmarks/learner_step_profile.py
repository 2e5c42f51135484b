"""Where one learner update spends its time on one core: the products against everything else.

    PYTHONPATH=. python benchmarks/learner_step_profile.py                  # td3bc and iql
    PYTHONPATH=. python benchmarks/learner_step_profile.py --learners td3bc --xla-flags \
        "--xla_cpu_experimental_ynn_fusion_type=+dot"

`learner_throughput.py` puts our learners at about two thirds to three quarters of a large
`jnp.dot`'s FP32 rate (issue 49 asks for 85%), and `learner_speed_levers.py` splits a step into a
per-sample part and a fixed part (5%). This script says what the per-sample part is. Each learner
runs in a child process pinned to one core before it imports JAX, with the sweeps' single-thread
XLA flags (plus `--xla-flags`): it times `--steps` updates unprofiled, then traces as many under
`jax.profiler`, which on CPU records every thunk XLA runs (one dot, one fused elementwise loop, a
copy). Each thunk's own time (its nested thunks' taken out) is matched to its instruction in the
compiled HLO: a thunk is a product if it is a `dot` or a fusion around one (XNNPACK/YNNPACK's), and
its FLOPs are 2 x the result's size x the contracted size, read off the HLO shapes. Printed: the
step's time by kind (products, elementwise loops, copies, random bits, control flow), the products'
own FP32 rate against the large dot measured in the same child, and the costliest products. The
profiler's overhead per thunk makes a traced step slower than an untraced one; both are printed.
Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time

SINGLE = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"

_INSTR = re.compile(r"^\s*(?:ROOT )?%([\w.\-]+) = (\S+?)(?:\{[\d,]*\})? (\w[\w\-]*)\((.*)$")
_COMP = re.compile(r"^(?:ENTRY )?%([\w.\-]+) \(.*\{\s*$")


def _dims(shape: str) -> tuple[int, ...] | None:
    m = re.fullmatch(r"[a-z]+\d*\[([\d,]*)\]", shape)
    return None if m is None else tuple(int(d) for d in m[1].split(",") if d)


def parse_hlo(text: str) -> tuple[dict, dict]:
    """(instruction name -> {op, dims, comp, line}, computation name -> [instruction names])."""
    instrs, comps, comp = {}, collections.defaultdict(list), None
    for line in text.splitlines():
        m = _COMP.match(line)
        if m:
            comp = m[1]
            continue
        m = _INSTR.match(line)
        if m:
            instrs[m[1]] = {"op": m[3], "dims": _dims(m[2]), "comp": comp, "line": line}
            comps[comp].append(m[1])
    return instrs, comps


def dot_flops(instrs: dict, name: str) -> float:
    """2 x result size x contracted size of the dot `name` (its operands' shapes from the HLO)."""
    line = instrs[name]["line"]
    lhs = re.search(r" dot\(%([\w.\-]+)", line)[1]
    contracting = [int(d) for d in re.search(r"lhs_contracting_dims=\{([\d,]*)\}", line)[1].split(",") if d]
    lhs_dims, out = instrs[lhs]["dims"], instrs[name]["dims"]
    size = 1
    for d in out:
        size *= d
    inner = 1
    for d in contracting:
        inner *= lhs_dims[d]
    return 2.0 * size * inner


def product_flops(instrs: dict, comps: dict, name: str) -> float:
    """The FLOPs of the dots a thunk runs: itself if a dot, the dots of its fused computation."""
    info = instrs.get(name)
    if info is None:
        return 0.0
    if info["op"] == "dot":
        return dot_flops(instrs, name)
    if info["op"] == "fusion":
        called = re.search(r"calls=%([\w.\-]+)", info["line"])
        if called:
            return sum(product_flops(instrs, comps, n) for n in comps.get(called[1], []))
    return 0.0


def _op_name(line: str) -> str:
    """The JAX operation an HLO instruction came from (its metadata's op_name, tail), or ""."""
    m = re.search(r'op_name="([^"]*)"', line)
    return "" if m is None else m[1].split("jit(update)/")[-1][-80:]


def kind_of(instrs: dict, name: str, flops: float) -> str:
    if flops:
        return "products (dot)"
    op = instrs.get(name, {}).get("op", "")
    if name.startswith("while") or op in ("while", "conditional", "call"):
        return "loops and branches (own time)"
    if op in ("copy", "transpose") or name.startswith("copy"):
        return "copies and transposes"
    if "rng" in name or "threefry" in name or op in ("rng-bit-generator",):
        return "random bits"
    if op == "fusion":
        return "fused elementwise / reductions"
    return "other (" + (op or name.split(".")[0]) + ")"


def exclusive_times(events: list) -> dict:
    """name -> own time in ns over one thread's events (nested events taken out of their parent)."""
    own = collections.Counter()
    stack: list = []
    for ev in sorted(events, key=lambda e: (e.start_ns, -e.duration_ns)):
        while stack and ev.start_ns >= stack[-1][1]:
            stack.pop()
        if stack:
            own[stack[-1][0]] -= ev.duration_ns
        own[ev.name] += ev.duration_ns
        stack.append((ev.name, ev.start_ns + ev.duration_ns))
    return own


def child(learner: str, steps: int, core: int) -> dict:
    os.sched_setaffinity(0, {core})  # before JAX starts its thread pools
    import dataclasses

    import jax
    import numpy as np

    sys.path.insert(0, os.path.dirname(__file__))
    from learner_throughput import N_DATA, measured_matmul_rate, synthetic

    from activerl.datasets.replay_buffer import ReplayBuffer
    from activerl.datasets.transitions import DataSpec, Transitions
    from activerl.learners import get_learner

    data = synthetic()
    t = Transitions(**data, timeouts=np.zeros(N_DATA, bool), episode_ids=np.zeros(N_DATA, np.int64))
    spec, buffer = DataSpec.from_transitions(t), ReplayBuffer.from_transitions(t).arrays()
    defn = get_learner(learner)
    cfg = dataclasses.replace(defn.config_cls(), hidden_dims=(256, 256), batch_size=256)
    state = defn.init(jax.random.PRNGKey(0), spec, cfg)
    train = jax.jit(lambda s, b, k: defn.train(s, b, steps, k))
    compiled = train.lower(state, buffer, jax.random.PRNGKey(1)).compile()
    instrs, comps = parse_hlo(compiled.as_text())
    out, _ = compiled(state, buffer, jax.random.PRNGKey(1))
    jax.block_until_ready(out)
    start = time.perf_counter()
    out, _ = compiled(out, buffer, jax.random.PRNGKey(2))
    jax.block_until_ready(out)
    untraced = (time.perf_counter() - start) / steps
    with tempfile.TemporaryDirectory() as trace_dir:
        jax.profiler.start_trace(trace_dir)
        start = time.perf_counter()
        out, _ = compiled(out, buffer, jax.random.PRNGKey(3))
        jax.block_until_ready(out)
        traced = (time.perf_counter() - start) / steps
        jax.profiler.stop_trace()
        xplane = sorted(glob.glob(os.path.join(trace_dir, "**", "*.xplane.pb"), recursive=True))[-1]
        profile = jax.profiler.ProfileData.from_file(xplane)
    own, calls = collections.Counter(), collections.Counter()
    for plane in profile.planes:
        for line in plane.lines:
            thunks = [ev for ev in line.events if ev.name in instrs]
            for name, ns in exclusive_times(thunks).items():
                own[name] += ns
            calls.update(ev.name for ev in thunks)
    kinds, products = collections.defaultdict(float), []
    for name, ns in own.items():
        flops = product_flops(instrs, comps, name)
        kinds[kind_of(instrs, name, flops)] += ns / 1e9 / steps
        if flops:
            shape = instrs[name]["dims"]
            per_step = calls[name] / steps
            products.append({"name": name, "out": shape, "per_step": per_step,
                             "seconds": ns / 1e9 / steps, "flops": flops * per_step,
                             "what": _op_name(instrs[name]["line"])})
    return {"learner": learner, "untraced_s": untraced, "traced_s": traced, "kinds": dict(kinds),
            "products": products, "dot_rate": measured_matmul_rate()}


def report(r: dict, top: int) -> None:
    step = sum(r["kinds"].values())
    prod_flops = sum(p["flops"] for p in r["products"])
    prod_s = r["kinds"].get("products (dot)", 0.0)
    dot = r["dot_rate"]
    untraced = r["untraced_s"]
    print(f"\n## {r['learner']}: {1 / untraced:.1f} updates/s untraced ({1e3 * untraced:.2f} ms), "
          f"traced {1e3 * r['traced_s']:.2f} ms, thunks' own time {1e3 * step:.2f} ms a step")
    print(f"large dot (2048^3) in this child: {dot / 1e9:.1f} GFLOP/s")
    print(f"products in the HLO: {prod_flops / 1e9:.3f} GFLOP a step, untraced "
          f"{prod_flops / untraced / 1e9:.1f} GFLOP/s = {100 * prod_flops / untraced / dot:.0f}% "
          f"of the large dot")
    print("\n| kind | ms a step (traced) | share |\n|---|---|---|")
    for kind, s in sorted(r["kinds"].items(), key=lambda kv: -kv[1]):
        print(f"| {kind} | {1e3 * s:.3f} | {100 * s / step:.0f}% |")
    if prod_s:
        rate = prod_flops / prod_s
        print(f"\nproducts alone: {rate / 1e9:.1f} GFLOP/s = {100 * rate / dot:.0f}% of the large dot; "
              f"a step with nothing but its products would reach that; "
              f"{100 * (1 - prod_s / step):.0f}% of the "
              f"traced step is other work")
    print(f"\ncostliest products (of {len(r['products'])}):\n\n| thunk | result | per step | ms a step | "
          f"GFLOP/s | % of large dot | from |\n|---|---|---|---|---|---|---|")
    for p in sorted(r["products"], key=lambda p: -p["seconds"])[:top]:
        rate = p["flops"] / p["seconds"] if p["seconds"] else float("nan")
        print(f"| {p['name']} | {list(p['out'])} | {p['per_step']:.2f} | {1e3 * p['seconds']:.3f} | "
              f"{rate / 1e9:.1f} | {100 * rate / dot:.0f}% | {p['what']} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--learners", nargs="+", default=["td3bc", "iql"])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--core", type=int, default=0)
    p.add_argument("--xla-flags", default="", help="extra XLA flags for the children")
    p.add_argument("--top", type=int, default=12, help="products listed per learner")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.steps, args.core)))
        return
    env = {**os.environ, "XLA_FLAGS": f"{SINGLE} {args.xla_flags}".strip()}
    print(f"XLA_FLAGS={env['XLA_FLAGS']}; {args.steps} updates, batch 256, 256x256, obs 17, act 6, "
          f"core {args.core}")
    for learner in args.learners:
        cmd = [sys.executable, __file__, "--child", learner, "--steps", str(args.steps),
               "--core", str(args.core)]
        out = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if out.returncode != 0:
            raise SystemExit(f"the {learner} child failed (exit {out.returncode}):\n{out.stderr[-3000:]}")
        report(json.loads(out.stdout.strip().splitlines()[-1]), args.top)


if __name__ == "__main__":
    main()
