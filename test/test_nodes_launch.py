"""launch/cosim.launch.py (needs launch/launch_ros, absent here): static checks only."""
import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
pytestmark = pytest.mark.ros


def test_launch_file_parses_and_starts_the_declared_console_scripts():
    src = open(os.path.join(ROOT, "launch", "cosim.launch.py"), encoding="utf-8").read()
    ast.parse(src)
    assert "def generate_launch_description" in src
    setup = open(os.path.join(ROOT, "setup.py"), encoding="utf-8").read()
    for exe in set(re.findall(r'executable="(\w+)"', src)):
        assert f"{exe} = pistontribo_ros.nodes.{exe}:main" in setup, exe
    assert {"dynamics_node", "lubrication_node", "recorder_node", "bench_replay_node"} <= \
        set(re.findall(r'executable="(\w+)"', src))
    assert "fastdds_shm.xml" in src and "use_sim_time" in src


def test_every_node_module_has_a_main_and_the_jazzy_shutdown_idiom():
    for name in ("dynamics_node", "lubrication_node", "bench_replay_node", "recorder_node"):
        src = open(os.path.join(ROOT, "pistontribo_ros", "nodes", f"{name}.py"), encoding="utf-8").read()
        assert "def main(args=None)" in src
        assert "except (KeyboardInterrupt, ExternalShutdownException)" in src
        assert "rclpy.try_shutdown()" in src and "destroy_node()" in src
