import os
from glob import glob

from setuptools import find_packages, setup

package_name = "pistontribo_ros"


def _version():
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, package_name, "__init__.py"), encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("__version__"):
                return line.split("=")[1].strip().strip('"')
    raise RuntimeError("no __version__ in pistontribo_ros/__init__.py")


setup(
    name=package_name,
    version=_version(),
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob("config/*"))),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    package_data={package_name: ["data/*"]},
    include_package_data=True,
    install_requires=["setuptools", "numpy", "scipy", "numba", "ducc0", "pyyaml", "rosbags", "mcap", "matplotlib", "threadpoolctl"],
    zip_safe=True,
    maintainer="pistontribo_ros maintainers",
    maintainer_email="maintainers@users.noreply.pistontriboros.example",
    description="Piston skirt + ring-pack tribodynamics co-simulation for ROS 2 Jazzy.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "pistontribo = pistontribo_ros.cli:main",
            "dynamics_node = pistontribo_ros.nodes.dynamics_node:main",
            "lubrication_node = pistontribo_ros.nodes.lubrication_node:main",
            "bench_replay_node = pistontribo_ros.nodes.bench_replay_node:main",
            "recorder_node = pistontribo_ros.nodes.recorder_node:main",
        ],
    },
)
