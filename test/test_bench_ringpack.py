"""bench/ringpack.py: one row per solve, with the linear-solve time split by system."""
import math
import os

from _bench import ROOT, load_bench


def test_ringpack_rows_split_the_linear_solves_and_restore_the_solver():
    from pistontribo_ros.core import contact, reynolds
    from pistontribo_ros.core.config import load_config
    rp = load_bench("ringpack")
    before = (contact.solve_reynolds, reynolds._fgmres, reynolds._Multigrid.solve, reynolds._Border.__init__)
    cfg = load_config(os.path.join(ROOT, "config", "f1_v10.yaml"))
    out = list(rp.rows(cfg, (60, 9), "major", math.radians(90.0), math.radians(2.0), 2, cold=True))
    assert [r["label"] for r in out] == ["step 0", "step 1 trial 0", "step 1 trial 1"]
    for r in out:
        assert r["ok"] and r["nit"] >= 1 and r["lin"] >= r["nit"] and len(r["loads"]) == 2
        newton, rings = r["split"]  # the Newton systems and the rings' share (their border)
        assert 0.0 < newton and 0.0 < rings and newton + rings <= r["wall"]
    assert out[0]["loads"][1] > 0.0  # the compression ring carries its gas load
    # the bench wraps private solver functions: they are put back afterwards
    assert (contact.solve_reynolds, reynolds._fgmres, reynolds._Multigrid.solve,
            reynolds._Border.__init__) == before
