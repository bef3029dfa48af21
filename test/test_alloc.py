"""core.alloc: the solver processes keep freed field-sized arrays in the heap (no page faults on
reuse).  Run in a subprocess: the setting is process-wide."""

import platform
import subprocess
import sys
import textwrap

import pytest

_PROBE = textwrap.dedent("""
    import resource, sys
    import numpy as np
    from pistontribo_ros.core.alloc import keep_freed_arrays
    ok = keep_freed_arrays() if sys.argv[1] == "on" else None
    def faults(n=20):  # a rolling set of 1800x180 fields, as a solve allocates and frees them
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        keep = []
        for _ in range(n):
            keep.append(np.ones((180, 1800)))
            if len(keep) > 6:
                keep.pop(0)
        return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / n
    faults()
    print(ok, max(faults() for _ in range(3)))
""")


def _probe(mode):
    out = subprocess.run([sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True)
    ok, per_alloc = out.stdout.split()
    return ok, float(per_alloc)


@pytest.mark.skipif(not (sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"),
                    reason="glibc mallopt only")
def test_freed_fields_are_reused_without_page_faults():
    ok, per_alloc = _probe("on")
    assert ok == "True"
    # a fresh 2.6 MB mapping is ~630 faults; reused heap memory none
    assert per_alloc < 5.0


def test_refused_or_missing_mallopt_changes_nothing(monkeypatch):
    from pistontribo_ros.core import alloc
    monkeypatch.setattr(alloc.sys, "platform", "darwin")
    assert alloc.keep_freed_arrays() is False
