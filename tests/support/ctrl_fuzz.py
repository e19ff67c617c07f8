"""Fuzzing QuadController.fmu, QuadClosedLoop.fmu and QuadSensors.fmu (run in a subprocess by
tests/control/test_controller_robustness.py, so that a crash is a signal, not a dead test session).

    python tests/support/ctrl_fuzz.py FMU EXAMPLES TABLE

Each example instantiates the FMU and plays a random sequence of calls: values set in and
out of range (NaN, infinities, the variables' bounds and beyond), in any phase, steps of
random size, FMU states saved, restored and serialised, the life cycle's calls in any order.
Every call must return (no crash, no hang); a call the standard and the variable table allow
must succeed and one they forbid must fail; every output read must be a finite number. At
the end it prints the number of examples and of legal calls per function.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

FUZZ = Path(__file__).resolve()
INSTANTIATED, INIT, STEPPING, TERMINATED, ERROR = "instantiated", "init", "step", "term", "err"
LEGAL: Counter = Counter()


def fuzz(fmu_path, examples, table, env=None):
    """Runs this script on `fmu_path` in a subprocess (a crash is a signal, not a dead test
    session) and asserts that it passed and went deep; returns the legal calls per function."""
    out = subprocess.run([sys.executable, str(FUZZ), str(fmu_path), str(examples), str(table)],
                         capture_output=True, text=True, timeout=600, cwd=FUZZ.parent,
                         env={**os.environ, **(env or {})})
    # A negative return code is a signal (a crash); hypothesis prints the failing sequence.
    assert out.returncode == 0, f"exit {out.returncode}:\n{out.stdout[-3000:]}{out.stderr[-5000:]}"
    assert f"examples: {examples}" in out.stdout
    legal = {name: int(n) for name, n in re.findall(r"^(fmi2[\w ]+): (\d+) legal", out.stdout,
                                                    re.M)}
    # The sequences went deep: initialised, stepped, read, saved states, terminated (each in
    # more than one example in 25 on average; a fuzzer stuck before initialisation reaches none).
    for name in ("fmi2 exit", "fmi2DoStep", "fmi2GetReal", "fmi2getFMUstate", "fmi2 terminate"):
        assert legal.get(name, 0) > examples // 25, (name, legal)
    return legal


def main(path: str, examples: int, table: str) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    import quadfmu_build

    # The bounds the glue enforces: the table's (modelDescription.xml has no exclusive min).
    exclusive = {v["name"] for v in quadfmu_build.load_spec(Path(table))["variable"]
                 if v.get("min_exclusive", False)}
    md = read_model_description(path)
    unzipped = extract(path)
    variables = [v for v in md.modelVariables if v.causality in ("input", "parameter")]
    # The Real outputs (QuadEstimator.fmu's counters are Integers, read with fmi2GetReal
    # they would be unknown value references).
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    names = [v.name for v in variables]
    by_name = {v.name: v for v in variables}

    def bounds(v):
        lo = float(v.min) if v.min is not None else -1e300
        hi = float(v.max) if v.max is not None else 1e300
        return lo, hi

    def legal_value(v, x) -> bool:
        if not math.isfinite(x):
            return False
        lo, hi = bounds(v)
        excl = v.name in exclusive
        return (x > lo if excl and v.min is not None else x >= lo) and x <= hi

    # Mostly values a master would set, so that sequences live long enough to go deep.
    value = st.one_of(
        st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e300, -1e300]),
        st.floats(-3.0, 3.0), st.floats(0.5, 2.0), st.floats(0.5, 2.0), st.floats(0.5, 2.0),
    )
    call = st.one_of(
        st.tuples(st.just("set"), st.sampled_from(names), value),
        st.tuples(st.just("set_default_scaled"), st.sampled_from(names), st.floats(0.5, 2.0)),
        st.tuples(st.just("get"), st.just(None), st.just(None)),
        st.tuples(st.just("step"), st.sampled_from([1e-3, 0.01, 0.02, 0.3, 0.0, -0.01,
                                                    math.nan]), st.just(None)),
        st.tuples(st.just("step"), st.just(0.01), st.just(None)),
        st.tuples(st.just("state"), st.sampled_from(["get", "set", "serialize"]),
                  st.just(None)),
        st.tuples(st.just("life"), st.sampled_from(["setup", "enter", "exit", "terminate",
                                                    "reset"]), st.just(None)),
    )

    # Most sequences first initialise (after a few sets) so that they go on to step.
    start = [("life", "setup", None), ("life", "enter", None), ("life", "exit", None)]
    prologue = st.lists(st.tuples(st.just("set_default_scaled"), st.sampled_from(names),
                                  st.floats(0.5, 2.0)), max_size=4).map(lambda sets:
                                                                         [*sets, *start])

    # ... and many end the run.
    epilogue = st.sampled_from([[], [("get", None, None), ("life", "terminate", None)]])

    head = st.one_of(prologue, prologue, prologue, prologue, st.just([]))  # 4 in 5 start

    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.tuples(head, st.lists(call, min_size=4, max_size=15), epilogue)
           .map(lambda parts: parts[0] + parts[1] + parts[2]))
    def sequence(calls):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fuzz")
        fmu.instantiate()
        phase, t, saved = INSTANTIATED, 0.0, None
        try:
            for kind, a, b in calls:
                if phase == ERROR:
                    break
                ok, legal, name = True, True, kind
                try:
                    if kind in ("set", "set_default_scaled"):
                        v = by_name[a]
                        x = b if kind == "set" else float(v.start) * b
                        name = "fmi2Set"
                        settable = phase in (INSTANTIATED, INIT) or \
                            (v.causality == "input" and phase == STEPPING)
                        legal = settable and legal_value(v, x)
                        if v.type == "Integer":
                            x = 1 if not math.isfinite(x) else int(max(-9, min(9, x)))
                            legal = settable and int(v.min) <= x <= int(v.max)
                            fmu.setInteger([v.valueReference], [x])
                        else:
                            fmu.setReal([v.valueReference], [x])
                    elif kind == "get":
                        name = "fmi2GetReal"
                        legal = phase in (INIT, STEPPING, TERMINATED)
                        got = fmu.getReal([o.valueReference for o in outputs])
                        bad = [(o.name, g) for o, g in zip(outputs, got, strict=True)
                               if not math.isfinite(g)]
                        assert not bad, f"non-finite outputs {bad[:4]}"
                    elif kind == "step":
                        name = "fmi2DoStep"
                        # A legal step may still be refused if the state became non-finite;
                        # with the variables' bounds it must not.
                        legal = phase == STEPPING and math.isfinite(a) and a > 0
                        fmu.doStep(t, a)
                        t += a
                    elif kind == "state":
                        name = f"fmi2{a}FMUstate"
                        legal = phase != ERROR
                        if a == "get":
                            saved = (fmu.getFMUstate(), phase, t)
                        elif a == "set":
                            legal = saved is not None
                            if saved is None:
                                continue
                            fmu.setFMUstate(saved[0])
                            phase, t = saved[1], saved[2]
                        else:
                            state = fmu.getFMUstate()
                            blob = fmu.serializeFMUstate(state)
                            fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
                            fmu.freeFMUstate(state)
                    else:
                        name = f"fmi2 {a}"
                        if a == "setup":
                            legal = phase == INSTANTIATED
                            fmu.setupExperiment(startTime=0.0)
                        elif a == "enter":
                            legal = phase == INSTANTIATED
                            fmu.enterInitializationMode()
                            phase = INIT
                            continue
                        elif a == "exit":
                            legal = phase == INIT
                            try:
                                fmu.exitInitializationMode()
                            except FMICallException:
                                # Outside initialisation, or (legal) a vehicle or weights
                                # that allow no design: refused, not crashed.
                                phase = ERROR
                                continue
                            assert legal, f"exitInitializationMode succeeded in {phase}"
                            phase, t = STEPPING, 0.0
                            LEGAL[name] += 1
                            continue
                        elif a == "terminate":
                            legal = phase == STEPPING
                            fmu.terminate()
                            phase = TERMINATED
                            LEGAL[name] += 1
                            continue
                        else:
                            fmu.reset()
                            phase, t, saved = INSTANTIATED, 0.0, None
                            LEGAL[name] += 1
                            continue
                except FMICallException:
                    ok = False
                if ok:
                    assert legal, f"{name} {a!r} {b!r} succeeded in phase {phase}"
                    LEGAL[name] += 1
                else:
                    assert not legal, f"{name} {a!r} {b!r} refused in phase {phase}"
                    phase = ERROR
        finally:
            fmu.freeInstance()

    sequence()
    print(f"examples: {examples}")
    for name, n in sorted(LEGAL.items()):
        print(f"{name}: {n} legal")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
