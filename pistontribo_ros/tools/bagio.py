"""Read the suite's bags, complete or cut off by a crash (no ROS install needed).

``iter_messages(bag_path, topics=None)`` yields ``(topic, msgtype, log_time_ns, msg)`` for every
message, in the order the recorder wrote them, ``msg`` deserialized with rosbags' Jazzy
typestore (types found only in the bag's ros2msg schemas are registered from them).

Why not only rosbags' ``AnyReader``: it needs metadata.yaml and the MCAP summary section, which
the recorder writes when it closes the bag.  A recorder killed by ``kill -9`` leaves a
directory with no metadata.yaml and an .mcap without summary/footer; the data section is
still a valid sequence of records up to the last chunk the recorder flushed (it closes and
flushes a chunk every 0.5 s, and schemas/channels sit in the chunks that first use them).
So this module reads the MCAP *sequentially* with the ``mcap`` library's non-seeking
``StreamReader`` and stops, without error, at the first incomplete record.

``repair_bag(src, dst)`` rewrites such a bag as a complete rosbag2 directory (metadata.yaml +
indexed .mcap) so ``AnyReader``, ``ros2 bag`` and Foxglove's seeking reader open it;
``pistontribo inspect`` can read ``src`` through ``iter_messages`` directly.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["iter_messages", "find_mcap", "bag_info", "repair_bag", "BagError"]


class BagError(ValueError):
    """The path is not a bag (or holds no readable MCAP file)."""


def find_mcap(bag_path) -> Path:
    """The .mcap file of a rosbag2 directory (or the file itself)."""
    p = Path(bag_path)
    if p.is_file():
        if p.suffix != ".mcap":
            raise BagError(f"{p}: not an .mcap file")
        return p
    if not p.is_dir():
        raise BagError(f"{p}: no such bag (neither a rosbag2 directory nor an .mcap file)")
    meta = p / "metadata.yaml"
    if meta.is_file():
        import yaml

        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            for rel in info.get("relative_file_paths", []):
                if (p / rel).is_file() and rel.endswith(".mcap"):
                    return p / rel
        except Exception:  # noqa: BLE001 - fall back to globbing
            pass
    cands = sorted(p.glob("*.mcap"))
    if not cands:
        raise BagError(f"{p}: no .mcap file in this directory (is it a bag?)")
    return cands[0]


@dataclass
class _Decoder:
    typestore: object = None
    registered: set = field(default_factory=set)

    def __post_init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_JAZZY)

    def ensure(self, schema):
        name = schema.name
        if name in self.registered or name in self.typestore.types:
            return
        from rosbags.typesys import get_types_from_idl, get_types_from_msg

        text = schema.data.decode("utf-8")
        if schema.encoding == "ros2idl":
            self.typestore.register(get_types_from_idl(text))
        else:
            types = {}
            parts = text.split("=" * 80 + "\n")
            types.update(get_types_from_msg(parts[0], name))
            for part in parts[1:]:
                head, _, body = part.partition("\n")
                if head.startswith("MSG: "):
                    sub = head[5:].strip()
                    if "/msg/" not in sub:
                        sub = sub.replace("/", "/msg/", 1)
                    types.update(get_types_from_msg(body, sub))
            self.typestore.register(types)
        self.registered.add(name)

    def decode(self, data, msgtype):
        return self.typestore.deserialize_cdr(data, msgtype)


def _records(path: Path, state: dict):
    """(schemas, channels, message records) from a possibly truncated MCAP, sequentially."""
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as fh:
        reader = StreamReader(fh, record_size_limit=None)
        it = reader.records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - truncated or corrupt tail: stop here
                state["truncated"] = True
                state["error"] = f"{type(exc).__name__}: {exc}"
                break
            if isinstance(rec, Footer):
                state["complete"] = True
            yield rec


def iter_messages(bag_path, topics=None, *, raw=False, state=None):
    """Yield ``(topic, msgtype, log_time_ns, msg)`` of every message (``raw``: CDR bytes).

    Works on complete bags and on bags cut off by a crash (reads up to the last complete
    record).  ``topics``: iterable of topic names to keep (default all).  ``state`` (a dict,
    optional) is filled with ``complete`` (footer seen) and ``truncated`` flags.
    """
    from mcap.records import Channel, Message, Schema

    path = find_mcap(bag_path)
    with open(path, "rb") as fh:
        if fh.read(8)[:5] != b"\x89MCAP":
            raise BagError(f"{path}: not an MCAP file")
    keep = set(topics) if topics is not None else None
    state = {} if state is None else state
    state.setdefault("complete", False)
    state.setdefault("truncated", False)
    dec = _Decoder()
    schemas, channels = {}, {}
    for rec in _records(path, state):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                continue
            if keep is not None and ch.topic not in keep:
                continue
            sch = schemas.get(ch.schema_id)
            msgtype = sch.name if sch is not None else ""
            if raw:
                yield ch.topic, msgtype, rec.log_time, rec.data
                continue
            if sch is None:
                raise BagError(f"{path}: channel {ch.topic} has no schema")
            dec.ensure(sch)
            yield ch.topic, msgtype, rec.log_time, dec.decode(rec.data, msgtype)


def bag_info(bag_path) -> dict:
    """Counts per topic, types, whether the bag is complete, custom_data (if metadata.yaml)."""
    state = {}
    counts, types = {}, {}
    first = None
    for topic, msgtype, _ts, _m in iter_messages(bag_path, raw=True, state=state):
        if first is None:
            first = topic
        counts[topic] = counts.get(topic, 0) + 1
        types[topic] = msgtype
    p = Path(bag_path)
    custom = {}
    meta = p / "metadata.yaml" if p.is_dir() else None
    if meta is not None and meta.is_file():
        import yaml

        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        custom = info.get("custom_data") or {}
    return {"counts": counts, "types": types, "first_topic": first,
            "complete": bool(state.get("complete")) and meta is not None and meta.is_file(),
            "truncated": bool(state.get("truncated")) or not state.get("complete"),
            "custom_data": custom, "mcap": str(find_mcap(bag_path))}


def repair_bag(src, dst) -> Path:
    """Rewrite a (possibly truncated) bag as a complete rosbag2/MCAP directory at ``dst``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    dst = Path(dst)
    conns = {}
    with Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for topic, msgtype, t, data in iter_messages(src, raw=True):
            if topic not in conns:
                if msgtype not in ts.types:
                    raise BagError(f"{topic}: type {msgtype} is not a standard Jazzy type")
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, data)
        w.set_custom_data("pistontribo.repaired_from", os.fspath(src))
    return dst
