#!/usr/bin/env python3
"""Interop check with an independent DDS implementation (Eclipse Cyclone DDS).

Publishes an instruction as std_msgs/String on /instruction and decodes the node's
answer on /target_area_likelihood with Python types built at run time from the .msg
files in msg/ (so a field that differs between msg/ and the Rust structs breaks the
decoding here). Then calls the node's rank_areas service as a ROS 2 client does on the
wire: a RankAreas_Request_ (built from msg/srv/RankAreas.srv) on the topic
rq/target_area_node/rank_areasRequest, the RankAreas_Response_ read from
rr/target_area_node/rank_areasReply. Run inside the private network namespace the
Rust test makes, with the node already started. Exit 0 and one JSON line on success.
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


def msg_type(name, known, text=None, typename=None):
    """An IdlStruct for msg/msg/<name>.msg (or the definition `text`), fields in file
    order: Python source is generated from the file and executed, as rosidl would
    generate it."""
    typename = typename or f"mmcgan_msgs::msg::dds_::{name}_"
    lines = [
        "@dataclass",
        f"class {name}_(IdlStruct, typename=\"{typename}\"):",
    ]
    if text is None:
        text = (ROOT / "msg" / "msg" / f"{name}.msg").read_text()
    for line in text.splitlines():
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
    answer = None
    while answer is None and time.monotonic() < deadline:
        for s in reader.take(N=10):
            if getattr(s, "instruction", None) == text:
                answer = summary(s)
        time.sleep(0.02)
    if answer is None:
        print("no answer within 30 s", file=sys.stderr)
        return 3

    # The service, as ROS 2 names and types it on DDS.
    known["mmcgan_msgs/TargetAreaLikelihoodArray"] = Answer
    request_text, response_text = (ROOT / "msg" / "srv" / "RankAreas.srv").read_text().split("---")
    Request = msg_type("RankAreas_Request", known, request_text,
                       "mmcgan_msgs::srv::dds_::RankAreas_Request_")
    Response = msg_type("RankAreas_Response", known, response_text,
                        "mmcgan_msgs::srv::dds_::RankAreas_Response_")
    replies = DataReader(dp, Topic(dp, "rr/target_area_node/rank_areasReply", Response), qos=qos)
    requests = DataWriter(dp, Topic(dp, "rq/target_area_node/rank_areasRequest", Request), qos=qos)
    while time.monotonic() < deadline:
        if requests.get_matched_subscriptions() and replies.get_matched_publications():
            break
        time.sleep(0.05)
    else:
        print("the rank_areas service did not match within 30 s", file=sys.stderr)
        return 4
    context = "The robot is holding the cup."
    requests.write(Request(instruction=text, context=context))
    while time.monotonic() < deadline:
        for r in replies.take(N=10):
            if getattr(r, "answer", None) is not None and r.answer.instruction == text:
                answer["service"] = summary(r.answer)
                print(json.dumps(answer))
                return 0
        time.sleep(0.02)
    print("no reply from rank_areas within 30 s", file=sys.stderr)
    return 5


def summary(s):
    return {
        "sequence": s.sequence,
        "status": s.status,
        "message": s.message,
        "instruction": s.instruction,
        "context": s.context,
        "areas": [
            {"id": a.area_id, "rank": a.rank, "p": list(a.probabilities),
             "binarised": a.binarised_score, "class": a.predicted_class}
            for a in s.areas
        ],
        "unscored": [u.area_id for u in s.unscored],
    }


if __name__ == "__main__":
    sys.exit(main())
