"""A few hundred bad or extreme values through the public API (tests/fuzz_inputs.py lists them):
each one works and is stored as the SI value it stands for, or is refused with a clear error naming
the input, in bounded time.  The cases run in child processes, several hundred per process, so that
a crash or a hang fails this test (naming the case) instead of killing the test run."""
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SEED = 20261215
CHUNKS = 2          # child processes; each imports openmmdem once and runs its share of the cases
TIMEOUT = 300       # s per child: the cases take a few seconds in all, so only a hang reaches it

ALLOWED = {"type": {"TypeError"}, "value": {"ValueError", "IndexError"},
           "either": {"TypeError", "ValueError", "IndexError", "OverflowError", "OpenMMException"}}


def _run_chunk(start, stop):
    """(results, error): the JSON lines of cases start..stop-1 and, if the child died or hung, why."""
    cmd = [sys.executable, os.path.join(HERE, "fuzz_inputs.py"), str(SEED), str(start), str(stop)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, cwd=HERE)
        out, err, code = proc.stdout, proc.stderr, proc.returncode
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        err, code = "", "timeout"
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    results = [r for r in lines if "expect" in r]
    if code != 0:
        last = [r for r in lines if "start" in r][-1:]
        return results, f"child exited with {code} at case {last}: {err[-2000:]}"
    return results, None


def _judge(r):
    """None if the outcome is what the case expects, else why not."""
    if r["ok"]:
        if r["expect"] in ("type", "value"):
            return "accepted a value it should refuse (a silent coercion)"
        if r["expect"] == "accept" and r["stored"] is not None:
            want, got = r["expected"], r["stored"]
            if isinstance(want, str) or isinstance(got, str):
                return None if want == got else f"stored {got!r}, not {want!r}"
            if not np.allclose(np.asarray(got, float), np.asarray(want, float), rtol=1e-6, atol=0):
                return f"stored {got!r}, not the SI value {want!r}"
        return None
    if r["expect"] == "accept":
        return f"refused a good value: {r['error']}: {r['message']}"
    if not set(r["kinds"]) & ALLOWED[r["expect"]]:
        return f"raised {r['error']} ({r['kinds']}), not one of {sorted(ALLOWED[r['expect']])}: {r['message']}"
    message = r["message"]
    if not message.strip() or "in method '" in message:   # empty, or a raw SWIG message
        return f"unclear message: {message!r}"
    if r["expect"] in ("type", "value"):
        if r["word"].lower() not in message.lower():
            return f"message does not name the input {r['word']!r}: {message}"
        if r["value_str"] is not None and r["value_str"] not in message and r["value_repr"] not in message:
            return f"message does not name the value {r['value_repr']}: {message}"
    return None


def test_bad_and_extreme_inputs_work_or_are_refused_clearly():
    sys.path.insert(0, HERE)
    import fuzz_inputs

    n = len(fuzz_inputs.cases(SEED))
    assert n >= 300
    edges = np.linspace(0, n, CHUNKS + 1).astype(int)
    results, problems = [], []
    for start, stop in zip(edges[:-1], edges[1:]):
        chunk, error = _run_chunk(int(start), int(stop))
        results += chunk
        if error:
            problems.append(error)
    for r in results:
        why = _judge(r)
        if why:
            problems.append(f"case {r['case']} {r['target']} = {r['value']} (expects {r['expect']}): {why}")
    assert not problems, f"{len(problems)} of {n} cases:\n" + "\n".join(problems[:40])
    assert len(results) == n
    kinds = {r["expect"] for r in results}
    assert kinds == {"accept", "type", "value", "either"}
