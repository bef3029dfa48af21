"""Pure numerical core of pistontribo_ros (numpy/scipy/numba only; never imports rclpy)."""

import os as _os

# numba's 'omp' threading layer (GNU libgomp) keeps its worker threads spinning after each
# parallel region (300,000 spins by default).  The solver alternates parallel kernels (fine
# multigrid level) with serial ones (coarse levels) and pocketfft's own threads, which the
# spinning workers then slow down: elastic 900x90 bench solve 6.3-6.6 s by default, 3.9-4.2 s
# with GOMP_SPINCOUNT=3000 (3.6-3.8 s fully passive, but the all-parallel rigid 1800x180 solve
# is ~20 % slower passive and ~7 % slower with 3000 spins; /tmp/diag/prof.py, 2026-12-16).
# libgomp reads it when numba first loads it, i.e. at the first parallel kernel; a value the
# user set wins.
_os.environ.setdefault("GOMP_SPINCOUNT", "3000")
