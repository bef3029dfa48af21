"""bench/ab.py reads bench/solver.py's own table (a format change must fail here, not in an A/B run)."""
import os
import subprocess
import sys

from _bench import ROOT, load_bench


def test_ab_parses_the_rows_solver_py_prints():
    ab = load_bench("ab")
    out = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "solver.py"), "--no-naive", "--repeats", "1",
                          "--mesh", "40x7", "--mesh", "60x9", "--kind", "rigid"],
                         capture_output=True, text=True, check=True, timeout=300).stdout
    rows = list(ab.parse_bench(out))
    assert [(k, m) for k, m, *_ in rows] == [("rigid", "40x7"), ("rigid", "60x9")]
    for _, _, wall, nit, lin, ok, load in rows:
        assert wall > 0 and nit >= 1 and lin >= 1 and ok and load > 0
    table = [ln for ln in out.splitlines() if ab.ROW.match(ln)]
    assert len(table) == 2 and all(ln.split()[-3:] == ["-", "-", "-"] for ln in table)  # --no-naive: no reference


def test_ab_alternates_abba_and_summarises_each_case():
    ab = load_bench("ab")
    seen = []

    def fake_run(script, bench_args):
        seen.append(script)
        w = 10.0 if script == "a" else 5.0
        return [("rigid", "40x7", w, 2, 4, True, 1.0)]

    ab.run_bench = fake_run
    res = {"A": [], "B": []}
    for side, rows in ab.alternate({"A": "a", "B": "b"}, 3, []):
        res[side].append(rows)
    assert seen == ["a", "b", "b", "a", "a", "b"]
    (line,) = list(ab.summarise(res))
    assert "B/A 0.500" in line and "2/4 2/4 2/4" in line
