"""The node tests' ROS domain ids: distinct within a test process and across test processes."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# a test process that takes n domain ids, prints them and holds them until its stdin closes
_HOLDER = ("import sys; sys.path[:0] = [sys.argv[1], sys.argv[1] + '/test']; import _rostest; "
           "ids = [_rostest._fresh_domain() for _ in range(int(sys.argv[2]))]; "
           "print(' '.join(map(str, ids)), flush=True); sys.stdin.read()")


def _holder(n):
    return subprocess.Popen([sys.executable, "-c", _HOLDER, ROOT, str(n)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_test_processes_never_draw_the_same_domain():
    # 40 + 40 of the 101 ids: room for a suite running beside this one
    a = _holder(40)
    try:
        ids_a = [int(v) for v in a.stdout.readline().split()]
        b = _holder(40)
        try:
            ids_b = [int(v) for v in b.stdout.readline().split()]
            assert len(set(ids_a)) == len(set(ids_b)) == 40
            assert all(100 <= d <= 200 for d in ids_a + ids_b)
            assert not set(ids_a) & set(ids_b)
            a.communicate("")  # a's ids are released when it exits
            c = _holder(40)
            out, err = c.communicate("")
            assert c.returncode == 0, err
            assert not {int(v) for v in out.split()} & set(ids_b)
        finally:
            b.communicate("")
    finally:
        if a.poll() is None:
            a.communicate("")
