"""Co-simulation for users with a full ROS 2 Jazzy install (launch + launch_ros):

    ros2 launch pistontribo_ros cosim.launch.py [params_file:=FILE] [bag_path:=DIR] [gas:=model|FILE]
                                                [record:=true|false]

Starts the same node processes as ``pistontribo run``, all with ``--params-file`` (default: the
installed config/f1_v10.yaml) and use_sim_time.  With ``gas:=FILE`` (a bench CSV
crank_angle_deg,pressure_Pa, or an MCAP bag of /bench/cylinder_pressure + /bench/crank) the
bench_replay_node replays it and the dynamics node takes the gas pressure from the bench topics;
with a live bench publishing those topics, use ``gas:=live``.  Large arrays need the shipped
Fast DDS profile: this file sets FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE
and RMW_IMPLEMENTATION=rmw_fastrtps_cpp unless they are already set.  The launch ends when the
dynamics node exits (window completed or failed).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler,
                            SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    share = get_package_share_directory("pistontribo_ros")
    params = LaunchConfiguration("params_file").perform(context) or os.path.join(share, "config", "f1_v10.yaml")
    bag = LaunchConfiguration("bag_path").perform(context)
    gas = LaunchConfiguration("gas").perform(context)
    record = LaunchConfiguration("record").perform(context).lower() in ("1", "true", "yes")
    common = [params, {"use_sim_time": True}]
    actions = []
    if record:
        rec = {"bag_path": bag} if bag else {}
        actions.append(Node(package="pistontribo_ros", executable="recorder_node", name="recorder_node",
                            parameters=common + [rec], output="screen"))
    # the two sides solve in parallel: half the cores each for numba (oversubscription is very slow)
    threads = os.environ.get("NUMBA_NUM_THREADS") or str(max(1, (os.cpu_count() or 2) // 2))
    for side in ("major", "minor"):
        actions.append(Node(package="pistontribo_ros", executable="lubrication_node", name=f"lubrication_{side}",
                            parameters=common + [{"side": side, "wait_for_recorder": record}], output="screen",
                            additional_env={"NUMBA_NUM_THREADS": threads}))
    bench = gas not in ("", "model")
    if bench and gas != "live":
        actions.append(Node(package="pistontribo_ros", executable="bench_replay_node", name="bench_replay_node",
                            parameters=common + [{"source": gas, "min_subscribers": 2 if record else 1}],
                            output="screen"))
    dyn = Node(package="pistontribo_ros", executable="dynamics_node", name="dynamics_node",
               parameters=common + [{"wait_for_recorder": record, "params_file": params,
                                     "gas_input": "bench" if bench else "model"}], output="screen")
    actions.append(dyn)
    actions.append(RegisterEventHandler(OnProcessExit(target_action=dyn, on_exit=[EmitEvent(event=Shutdown(
        reason="dynamics_node finished"))])))
    return actions


def generate_launch_description():
    share = get_package_share_directory("pistontribo_ros")
    profile = os.path.join(share, "config", "fastdds_shm.xml")
    env = []
    if not (os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")):
        env += [SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE", profile),
                SetEnvironmentVariable("FASTDDS_DEFAULT_PROFILES_FILE", profile)]
    if not os.environ.get("RMW_IMPLEMENTATION"):
        env.append(SetEnvironmentVariable("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    return LaunchDescription(env + [
        DeclareLaunchArgument("params_file", default_value="", description="ROS 2 params file"),
        DeclareLaunchArgument("bag_path", default_value="", description="bag directory (must not exist)"),
        DeclareLaunchArgument("gas", default_value="model", description="model | bench CSV/MCAP | live"),
        DeclareLaunchArgument("record", default_value="true", description="start the recorder"),
        OpaqueFunction(function=_nodes),
    ])
