#!/usr/bin/env python3
"""Interop check with an independent DDS implementation (Eclipse Cyclone DDS).

Publishes an instruction as std_msgs/String on /instruction and decodes the node's
answer on /target_area_likelihood with Python types built at run time from the .msg
files in msg/ (so a field that differs between msg/ and the Rust structs breaks the
decoding here). Run inside the private network namespace the Rust test makes, with
the node already started. Exit 0 and one JSON line on success.
"""

import json
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct, types
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

ROOT = Path(__file__).resolve().parents[2]
PRIMITIVES = {
    "bool": bool,
    "uint8": types.uint8,
    "uint32": types.uint32,
    "uint64": types.uint64,
    "int32": types.int32,
    "float32": types.float32,
    "float64": types.float64,
    "string": str,
}


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: types.int32
    nanosec: types.uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class String_(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


KNOWN = {"builtin_interfaces/Time": Time_, "std_msgs/Header": Header_}


def msg_type(name, known):
    """An IdlStruct for msg/msg/<name>.msg, fields in file order: Python source is
    generated from the file and executed, as rosidl would generate it."""
    lines = [
        "@dataclass",
        f"class {name}_(IdlStruct, typename=\"mmcgan_msgs::msg::dds_::{name}_\"):",
    ]
    for line in (ROOT / "msg" / "msg" / f"{name}.msg").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        ty, field = line.split()[:2]
        m = re.fullmatch(r"([\w/]+)(\[(\d*)\])?", ty)
        base, arr, n = m.group(1), m.group(2), m.group(3)
        key = base if base in PRIMITIVES or base in known else f"mmcgan_msgs/{base}"
        t = f"T[{key!r}]"
        if arr and n:
            t = f"types.array[{t}, {int(n)}]"
        elif arr:
            t = f"types.sequence[{t}]"
        lines.append(f"    {field}: {t}")
    scope = {"dataclass": dataclass, "IdlStruct": IdlStruct, "types": types, "T": {**PRIMITIVES, **known}}
    exec("\n".join(lines), scope)
    return scope[f"{name}_"]


def main():
    known = dict(KNOWN)
    for name in ["TargetAreaLikelihood", "UnscoredArea"]:
        known[f"mmcgan_msgs/{name}"] = msg_type(name, known)
    Answer = msg_type("TargetAreaLikelihoodArray", known)

    text = sys.argv[1] if len(sys.argv) > 1 else "Put the cup on the table."
    domain = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    dp = DomainParticipant(domain)
    qos = Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(100),
    )
    reader = DataReader(dp, Topic(dp, "rt/target_area_likelihood", Answer), qos=qos)
    writer = DataWriter(dp, Topic(dp, "rt/instruction", String_), qos=qos)
    deadline = time.monotonic() + 30
    # Wait until the node's reader and writer have matched ours.
    while time.monotonic() < deadline:
        if writer.get_matched_subscriptions() and reader.get_matched_publications():
            break
        time.sleep(0.05)
    else:
        print("no match with the node within 30 s", file=sys.stderr)
        return 2
    writer.write(String_(data=text))
    while time.monotonic() < deadline:
        for s in reader.take(N=10):
            if getattr(s, "instruction", None) == text:
                print(json.dumps({
                    "sequence": s.sequence,
                    "status": s.status,
                    "message": s.message,
                    "context": s.context,
                    "areas": [
                        {"id": a.area_id, "rank": a.rank, "p": list(a.probabilities),
                         "binarised": a.binarised_score, "class": a.predicted_class}
                        for a in s.areas
                    ],
                    "unscored": [u.area_id for u in s.unscored],
                }))
                return 0
        time.sleep(0.02)
    print("no answer within 30 s", file=sys.stderr)
    return 3


if __name__ == "__main__":
    sys.exit(main())
