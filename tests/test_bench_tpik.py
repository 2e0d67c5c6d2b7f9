"""tools/bench_tpik.py at its smallest run: what it prints is what it measured, nothing else.

One table, a row per problem set and eta (the lab's 1 and ours, `KclConfig.eta`), with tpik's and
the reference's time, their ratio and their agreement; the reference skips the levels tpik skips.
The timings themselves are not asserted (one round of one batch each): the bench's full run
reports them (docs/control.md).
"""

from __future__ import annotations

import re
import subprocess
import sys

from conftest import REPO

from pipevision.control.kcl import KclConfig

HEADER = "| problem set | eta | tpik [ms] | tpik_literal [ms] | ratio | agreement |"


def test_bench_prints_one_measured_table():
    run = subprocess.run(
        [sys.executable, str(REPO / "tools" / "bench_tpik.py"), "--solves", "1"],
        capture_output=True, text=True, timeout=300, cwd=REPO,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    out = run.stdout
    assert "C++" not in out  # no remembered figure of the lab's code: it is not measured here
    lines = out.splitlines()
    i = lines.index(HEADER)
    rows = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    ours = f"{KclConfig().eta:g} (ours)"
    sets = sorted({r[0] for r in rows})
    assert len(sets) == 5 and len(rows) == 2 * len(sets)
    assert sorted((r[0], r[1]) for r in rows) == sorted(
        (s, e) for s in sets for e in ("1 (the lab's)", ours)
    )
    for _, _, fast, plain, ratio, agreement in rows:
        assert float(ratio) > 0.0 and float(fast) > 0.0 and float(plain) > 0.0
        assert float(agreement) <= 1e-9
    # the reference skips exactly the levels at activation 0, as tpik does, in the grasp as
    # evaluated (joint limits, manipulability, occlusion inactive there)
    skips = re.findall(r"^  (.+), eta .+: (\[.*\]) / (\[.*\]) of 9 levels$", out, re.M)
    assert len(skips) == len(rows)
    assert all(literal == fast for _, literal, fast in skips)
    assert {s: lit for s, lit, _ in skips if "as evaluated" in s} == {
        "grasp TPIK 1, as evaluated, Sat on": "[1, 2, 3]",
        "grasp TPIK 2, as evaluated, Sat on": "[1, 2, 3]",
    }
