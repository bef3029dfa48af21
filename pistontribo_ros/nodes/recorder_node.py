"""recorder_node: raw (CDR) subscriptions to every topic of the suite -> rosbag2 directory (MCAP).

The bag is written with rosbags' ``Writer(version=9, storage_plugin=MCAP)``:

* every MCAP channel carries its ``ros2msg`` schema (rosbags' Jazzy typestore generates the
  message definitions), so Foxglove and plain ``mcap`` readers decode it with no ROS install;
* compression, by default, is zstd *chunk* compression inside the MCAP (rosbags'
  ``CompressionMode.STORAGE``; metadata.yaml then says no file/message compression, which is
  what Foxglove needs);
* a timer closes the pending chunk and flushes the file every ``chunk_flush_s`` (default 0.5 s)
  so a bag cut off by a crash (kill -9) stays readable up to its last chunk: schemas and
  channels live in the chunks that first use them; ``pistontribo_ros.tools.bagio`` reads such a
  bag without its summary section / metadata.yaml;
* ``/pistontribo/run_info`` (JSON: parameter file text, package version, solver settings,
  command line) is written as the first message: messages that arrive before it are held back
  (at most ``wait_run_info_s``); its content also goes to metadata.yaml ``custom_data``;
* SIGINT / SIGTERM: stop taking new work, drain what DDS has already delivered, close the bag
  (summary + metadata.yaml); on an error the bag is closed the same way.

Subscriptions: the suite's fixed topic list (layouts.suite_topics) at start-up, plus any topic
under the suite prefixes that appears in the ROS graph later (type taken from the graph).
Reliable, KEEP_ALL (transient-local for the latched topics), so nothing is dropped.
"""

from __future__ import annotations

import json
import os
import signal
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .. import __version__, layouts
from . import _msgs as M


def _recorder_qos(topic: str) -> QoSProfile:
    if layouts.topic_qos_class(topic) == "latched":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder_node")
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.declare_parameter("bag_path", "")
        self.declare_parameter("compression", "zstd")  # zstd | none (chunk compression in the MCAP)
        self.declare_parameter("chunk_flush_s", 0.5)
        self.declare_parameter("wait_run_info_s", 10.0)
        self.declare_parameter("discover", True)
        self.declare_parameter("sides", ["major", "minor"])
        self.declare_parameter("extra_topics", [""])  # "name:pkg/msg/Type" entries

        path = self.get_parameter("bag_path").value or os.path.join(
            "bags", time.strftime("pistontribo_%Y%m%d_%H%M%S"))
        self.bag_path = os.path.abspath(path)
        comp = self.get_parameter("compression").value
        if comp not in ("zstd", "none"):
            raise ValueError(f"compression: must be 'zstd' or 'none', got {comp!r}")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.bag_path, version=9, storage_plugin=StoragePlugin.MCAP)
        if comp == "zstd":
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        os.makedirs(os.path.dirname(self.bag_path) or ".", exist_ok=True)
        self.writer.open()

        self.connections = {}  # topic -> rosbags Connection (added on first message)
        self.types = {}  # topic -> type name
        self.subs = {}
        self.counts = {}
        self.total = 0
        self.last_rx = time.monotonic()
        self.held = []  # messages that arrived before run_info
        self.run_info_seen = False
        self.first_rx = None
        self.closed = False

        topics = layouts.suite_topics(tuple(self.get_parameter("sides").value))
        for entry in self.get_parameter("extra_topics").value:
            if entry:
                name, tname = entry.rsplit(":", 1)
                topics[name] = tname
        for topic, tname in topics.items():
            self._subscribe(topic, tname)

        self.status_pub = self.create_publisher(M.msg_class(layouts.TOPIC_TYPES[layouts.RECORDER_STATUS]),
                                                layouts.RECORDER_STATUS, M.qos("latched"))
        self.status_pub.publish(M.string_msg({"state": "recording", "bag": self.bag_path,
                                              "topics": sorted(self.subs)}))
        M.wall_timer(self, float(self.get_parameter("chunk_flush_s").value), self._flush)
        if self.get_parameter("discover").value:
            M.wall_timer(self, 1.0, self._discover)
        self.get_logger().info(f"recording {len(self.subs)} topics to {self.bag_path}")

    # ------------------------------------------------------------------ subscriptions
    def _subscribe(self, topic, tname):
        if topic in self.subs:
            return
        try:
            cls = M.msg_class(tname)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().warning(f"cannot record {topic} ({tname}): {exc}")
            self.subs[topic] = None
            return
        if tname not in self.typestore.types:
            self.get_logger().warning(f"cannot record {topic}: {tname} not in the Jazzy typestore")
            self.subs[topic] = None
            return
        self.types[topic] = tname
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda data, t=topic: self._on_msg(t, data), _recorder_qos(topic), raw=True)

    def _discover(self):
        for topic, tnames in self.get_topic_names_and_types():
            if topic in self.subs or not topic.startswith(layouts.SUITE_PREFIXES):
                continue
            if len(tnames) == 1:
                self.get_logger().info(f"discovered {topic} ({tnames[0]}), recording it")
                self._subscribe(topic, tnames[0])

    # ------------------------------------------------------------------ writing
    def _on_msg(self, topic, data):
        ts = self.get_clock().now().nanoseconds
        self.last_rx = time.monotonic()
        if topic == layouts.RUN_INFO and not self.run_info_seen:
            self.run_info_seen = True
            self._write(topic, data, ts)
            self._set_custom_data(data)
            for item in self.held:
                self._write(*item)
            self.held.clear()
            return
        if not self.run_info_seen:
            if self.first_rx is None:
                self.first_rx = time.monotonic()
            if time.monotonic() - self.first_rx < float(self.get_parameter("wait_run_info_s").value):
                self.held.append((topic, bytes(data), ts))
                return
            self.get_logger().warning("no /pistontribo/run_info received: recording without it")
            self.run_info_seen = True
            for item in self.held:
                self._write(*item)
            self.held.clear()
        self._write(topic, data, ts)

    def _write(self, topic, data, ts):
        conn = self.connections.get(topic)
        if conn is None:
            conn = self.writer.add_connection(topic, self.types[topic], typestore=self.typestore)
            self.connections[topic] = conn
        self.writer.write(conn, ts, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.total += 1

    def _set_custom_data(self, data):
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import String

        try:
            text = deserialize_message(bytes(data), String).data
            info = json.loads(text)
        except Exception as exc:  # noqa: BLE001
            self.get_logger().warning(f"run_info is not JSON ({exc}); kept in the bag only")
            return
        self.writer.set_custom_data("pistontribo.run_info", text)
        for key in ("package_version", "command_line", "solver", "params_file_text"):
            if key in info:
                v = info[key]
                self.writer.set_custom_data(f"pistontribo.{key}", v if isinstance(v, str) else json.dumps(v))

    def _flush(self):
        """Close the pending chunk and flush the file so a crash loses at most chunk_flush_s."""
        st = self.writer.storage
        if st is None:
            return
        if hasattr(st, "close_chunk") and getattr(st, "chunk", None) is not None and st.chunk.bio.tell():
            st.close_chunk()
        if hasattr(st, "bio"):
            st.bio.flush()

    def close_bag(self):
        if self.closed:
            return
        self.closed = True
        if self.held:  # never lose messages because run_info did not come
            self.run_info_seen = True
            for item in self.held:
                self._write(*item)
            self.held.clear()
        self.writer.set_custom_data("pistontribo.recorder", json.dumps(
            {"package_version": __version__, "message_counts": self.counts}, sort_keys=True))
        self.writer.close()
        self.get_logger().info(f"bag closed: {self.bag_path} ({self.total} messages, "
                               f"{len(self.counts)} topics)")


def main(args=None):
    stop = {"flag": False}

    def _handler(signum, _frame):
        stop["flag"] = True

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    node = None
    rc = 0
    try:
        node = RecorderNode()
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        while not stop["flag"]:
            ex.spin_once(timeout_sec=0.1)
        # drain what DDS has delivered already: until 0.5 s without a message (at most 10 s)
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end and time.monotonic() - node.last_rx < 0.5:
            ex.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001
        print(f"recorder_node: error: {exc}", flush=True)
        rc = 1
    finally:
        if node is not None:
            try:
                node.close_bag()
            except Exception as exc:  # noqa: BLE001
                print(f"recorder_node: could not close the bag cleanly: {exc}", flush=True)
                rc = 1
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
