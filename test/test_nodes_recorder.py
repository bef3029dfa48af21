"""recorder_node: every message recorded, run_info first, schemas on every channel, crash-safe."""
import json
import os
import signal
import subprocess
import time

import pytest

from _rostest import HELPERS, PY, ros_env  # noqa: F401 (fixture)
from pistontribo_ros import layouts
from pistontribo_ros.tools import bagio

pytestmark = pytest.mark.ros


def _start_recorder(env, bag):
    return subprocess.Popen([PY, "-m", "pistontribo_ros.nodes.recorder_node", "--ros-args",
                             "-p", f"bag_path:={bag}", "-p", "use_sim_time:=true"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_recorder_records_every_message_and_closes_on_sigint(ros_env, tmp_path):
    bag = tmp_path / "bag"
    rec = _start_recorder(ros_env, bag)
    pub = subprocess.run([PY, os.path.join(HELPERS, "suite_pub.py"), "150"], env=ros_env,
                         capture_output=True, text=True, timeout=90)
    assert pub.returncode == 0, pub.stderr
    sent = json.loads(pub.stdout.strip().splitlines()[-1])
    time.sleep(0.5)
    rec.send_signal(signal.SIGINT)
    out, _ = rec.communicate(timeout=30)
    assert rec.returncode == 0, out
    info = bagio.bag_info(bag)
    assert info["complete"], info
    for topic, n in sent.items():
        assert info["counts"].get(topic) == n, (topic, n, info["counts"])
    assert info["first_topic"] == layouts.RUN_INFO
    assert json.loads(info["custom_data"]["pistontribo.run_info"])["package_version"] == "test"
    # every channel carries a ros2msg schema (plain mcap reader, no ROS)
    from mcap.reader import make_reader
    with open(bagio.find_mcap(bag), "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.channels
    for ch in summary.channels.values():
        sch = summary.schemas[ch.schema_id]
        assert sch.encoding == "ros2msg" and sch.data, ch.topic
    # and rosbags' AnyReader reads it with the Jazzy store
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert r.message_count == sum(sent.values()) + info["counts"][layouts.RECORDER_STATUS]


def test_recorder_killed_leaves_a_readable_bag(ros_env, tmp_path):
    bag = tmp_path / "bag"
    rec = _start_recorder(ros_env, bag)
    pub = subprocess.Popen([PY, os.path.join(HELPERS, "suite_pub.py"), "400", "0.01", "-v"],
                           env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = 0
    for line in pub.stdout:  # wait until a good part is published, then kill -9 mid-run
        seen = sum(json.loads(line).values())
        if seen > 600:
            break
    # what was received is on disk within chunk_flush_s; on a loaded machine the recorder may
    # also lag behind the publisher (once: 42 messages on disk 1 s after 600 published), so
    # the kill waits until more than 400 are on disk (at most 30 s)
    deadline = time.monotonic() + 30.0
    time.sleep(1.0)
    while time.monotonic() < deadline and len(list(bagio.iter_messages(bag, state={}))) <= 400:
        time.sleep(0.5)
    rec.send_signal(signal.SIGKILL)
    rec.communicate(timeout=10)
    pub.kill()
    pub.communicate(timeout=10)
    assert not (bag / "metadata.yaml").exists()
    state = {}
    msgs = list(bagio.iter_messages(bag, state=state))
    assert not state["complete"]
    assert len(msgs) > 400, len(msgs)
    assert msgs[0][0] == layouts.RUN_INFO
    states = [m for t, _ty, _ts, m in msgs if t == layouts.STATE]
    assert [int(m.data[0]) for m in states] == list(range(len(states)))  # no gap up to the cut
    fixed = bagio.repair_bag(bag, tmp_path / "fixed")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([fixed], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert r.message_count == len(msgs)
