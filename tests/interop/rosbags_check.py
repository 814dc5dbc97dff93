#!/usr/bin/env python3
"""Bag interop with rosbags (an independent rosbag2 implementation, PyPI).

    rosbags_check.py read BAG     -> one JSON line per message (topic, time, a digest)
    rosbags_check.py write BAG    -> writes a Jazzy bag (MCAP, version 9) of known content
    rosbags_check.py copy SRC DST sqlite3|mcap
                                  -> rewrites SRC message by message (raw CDR, QoS and
                                     custom data kept) with rosbags' own writer
"""

import json
import sys
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore


def digest(msg):
    name = type(msg).__name__
    if hasattr(msg, "encoding"):
        return {"encoding": msg.encoding, "width": int(msg.width), "height": int(msg.height),
                "bytes": int(len(msg.data)), "first": [int(b) for b in msg.data[:4]]}
    if hasattr(msg, "areas"):
        return {"sequence": int(msg.sequence), "status": int(msg.status), "instruction": msg.instruction,
                "areas": [[a.area_id, [float(p) for p in a.probabilities], int(a.rank)] for a in msg.areas],
                "unscored": [u.area_id for u in msg.unscored]}
    if hasattr(msg, "position"):
        return {"name": list(msg.name), "position": [float(p) for p in msg.position]}
    if hasattr(msg, "clock"):
        return {"sec": int(msg.clock.sec), "nanosec": int(msg.clock.nanosec)}
    if hasattr(msg, "data"):
        return {"data": msg.data}
    return {"type": name}


def read(path):
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([Path(path)], default_typestore=store) as r:
        for conn, t, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            print(json.dumps({"topic": conn.topic, "type": conn.msgtype, "t": t, "msg": digest(msg)}))


def write(path):
    ts = get_typestore(Stores.ROS2_JAZZY)
    String = ts.types["std_msgs/msg/String"]
    Image = ts.types["sensor_msgs/msg/Image"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    import numpy as np
    with Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ci = w.add_connection("/instruction", String.__msgtype__, typestore=ts)
        cd = w.add_connection("/head_rgbd_sensor/depth_registered/image_rect_raw", Image.__msgtype__, typestore=ts)
        data = np.arange(4 * 3 * 2, dtype=np.uint8)
        img = Image(header=Header(stamp=Time(sec=5, nanosec=7), frame_id="cam"), height=3, width=4,
                    encoding="16UC1", is_bigendian=0, step=8, data=data)
        w.write(cd, 5_000_000_007, ts.serialize_cdr(img, Image.__msgtype__))
        w.write(ci, 6_000_000_000, ts.serialize_cdr(String(data="Put the cup on the table."), String.__msgtype__))


def copy(src, dst, storage):
    from rosbags.rosbag2 import Reader
    ts = get_typestore(Stores.ROS2_JAZZY)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Reader(Path(src)) as r, Writer(Path(dst), version=9, storage_plugin=plugin) as w:
        from ruamel.yaml import YAML
        meta = YAML(typ="safe").load((Path(src) / "metadata.yaml").read_text())
        for k, v in (meta["rosbag2_bagfile_information"].get("custom_data") or {}).items():
            w.set_custom_data(k, v)
        out = {}
        for c in r.connections:
            out[c.id] = w.add_connection(c.topic, c.msgtype, typestore=ts,
                                         serialization_format=c.ext.serialization_format,
                                         offered_qos_profiles=c.ext.offered_qos_profiles)
        for c, t, raw in r.messages():
            w.write(out[c.id], t, raw)


if __name__ == "__main__":
    if sys.argv[1] == "copy":
        copy(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        {"read": read, "write": write}[sys.argv[1]](sys.argv[2])
