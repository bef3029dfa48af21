"""The shipped Fast DDS profile delivers 200 large (1.3 MB) images between two processes.

They go back to back in bursts of half the writer's KEEP_LAST depth (``FIELDS_DEPTH``): a
burst longer than the history lets a fast writer drop samples the reader has not yet
acknowledged, whatever the transport (DDS semantics; measured 178-200 of 200 for one burst of
200 with this profile).  The reader's history holds all 200 (shm_sub.py): a Python reader that
takes one message per spin can lag by more than the depth (one loss in a full `make test` run
with the fields' depth of 100 on the reader).  The product publishes 3 fields per side and
crank step."""
import os
import subprocess

import pytest

from _rostest import HELPERS, PY, ros_env  # noqa: F401 (fixture)
from pistontribo_ros.nodes._msgs import FIELDS_DEPTH

pytestmark = pytest.mark.ros


def test_shm_profile_delivers_200_of_200_large_images(ros_env):
    assert ros_env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("fastdds_shm.xml")
    sub = subprocess.Popen([PY, os.path.join(HELPERS, "shm_sub.py"), "200"], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = subprocess.run([PY, os.path.join(HELPERS, "shm_pub.py"), "200", str(FIELDS_DEPTH // 2)], env=ros_env,
                         capture_output=True, text=True, timeout=90)
    out, err = sub.communicate(timeout=90)
    assert pub.returncode == 0, pub.stderr
    assert sub.returncode == 0, err
    got, unique = (int(x) for x in out.split()[-2:])
    assert (got, unique) == (200, 200), out
