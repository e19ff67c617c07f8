"""Two batch libraries side by side in one process (say main's and a branch's build):
recording against not recording, and the vector env against the raw core, each library's
runs taking turns with the other's within every repeat, each ratio to its own library's
unrecorded run. Under load only such ratios mean anything (docs/benchmarks.md).

    python benchmarks/compare_libraries.py BEFORE.so AFTER.so [--repeats 9]
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from bench_timing import ratio, side_by_side

from quadfmu.batch import OUTPUT_NAMES, run_batch

POSE = ["X", "Y", "Z", "phi", "theta", "psi"]


def record_ratios(libraries: dict[str, str], repeats: int) -> None:
    """4096 vehicles x 500 steps at 1 ms, avx2 where the CPU has it, into reused buffers."""
    rng = np.random.default_rng(0)
    common = dict(rpm=3760 + rng.uniform(-5, 5, size=(4096, 4)), stop_time=0.5, step=1e-3)
    cases = {"pose": dict(record=POSE), "all": dict(record=list(OUTPUT_NAMES)),
             "pose float32": dict(record=POSE, dtype="float32")}
    runs = {}
    for lib_name, lib in libraries.items():
        runs[f"{lib_name} none"] = lambda lib=lib: run_batch(**common, record_every=0,
                                                             library=lib)
        for case, kw in cases.items():
            out = run_batch(**common, **kw, library=lib).records  # faulted in before timing
            runs[f"{lib_name} {case}"] = lambda lib=lib, kw=kw, out=out: run_batch(
                **common, **kw, out=out, library=lib)
    times = side_by_side(runs, repeats)
    for case in cases:
        print(f"record {case}: " + ", ".join(
            f"{name} {ratio(times, f'{name} {case}', f'{name} none'):.2f}x"
            for name in libraries) + " the unrecorded run")


def env_ratios(libraries: dict[str, str], repeats: int) -> None:
    """QuadHover-v0's vector env, 4096 vehicles x 50 actions x 10 physics steps, against the
    raw core flying the same vehicles for the same time."""
    from quadfmu.batch.gym import QuadHoverVectorEnv

    zero = np.zeros((4096, 4), np.float32)
    rpm = np.full((4096, 4), 3760.0)
    runs = {}
    for name, lib in libraries.items():
        env = QuadHoverVectorEnv(4096, library=lib, episode_seconds=1e3)

        def fly_env(env=env):
            env.reset(seed=0)
            for _ in range(50):
                env.step(zero)

        runs[f"{name} env"] = fly_env
        runs[f"{name} core"] = lambda lib=lib: run_batch(rpm=rpm, stop_time=0.5, step=0.01,
                                                         record_every=0, library=lib)
    times = side_by_side(runs, repeats)
    print("vector env: " + ", ".join(
        f"{name} {ratio(times, f'{name} env', f'{name} core'):.2f}x" for name in libraries)
        + " the raw core")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    libraries = {"before": args.before, "after": args.after}
    print(f"load {os.getloadavg()[0]:.1f}")
    record_ratios(libraries, args.repeats)
    env_ratios(libraries, args.repeats)
    print(f"load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
