"""The numerical core must stay importable and testable without ROS."""
import ast
import pathlib

CORE = pathlib.Path(__file__).resolve().parents[1] / "pistontribo_ros" / "core"


def test_no_rclpy_import_in_core():
    offenders = []
    for path in sorted(CORE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                root = n.split(".")[0]
                if root in {"rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "rosgraph_msgs",
                            "builtin_interfaces", "rosbags"}:
                    offenders.append(f"{path.name}: {n}")
    assert not offenders, offenders
    assert len(list(CORE.rglob("*.py"))) >= 3
