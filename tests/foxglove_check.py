"""Independent reader of a co-simulation recording's Foxglove views (used by tests/foxglove.rs).

Every message on a protobuf channel is decoded twice: by ``mcap_protobuf`` from the schema the
file embeds, and by the official Foxglove schemas from PyPI (``foxglove_schemas_protobuf``),
which share nothing with the Rust writer. Then the geometry is checked: every member's box lies
on the lane shapes of its run's road within 0.5 m, and every LocationFix falls inside the given
WGS84 box. Prints a JSON summary; exits 1 with the reasons when a check fails.

Usage: python foxglove_check.py RECORDING [NET]: with NET, the LocationFix box is the net's
``<location origBoundary>``, read here from the net file.
"""

from __future__ import annotations

import json
import math
import sys
from collections import Counter, defaultdict
from itertools import pairwise
from xml.etree import ElementTree

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

OFFICIAL = {
    "foxglove.SceneUpdate": SceneUpdate,
    "foxglove.FrameTransforms": FrameTransforms,
    "foxglove.LocationFix": LocationFix,
}


def distance_to_polyline(x: float, y: float, pts: list[tuple[float, float]]) -> float:
    best = math.inf
    for (ax, ay), (bx, by) in pairwise(pts):
        dx, dy = bx - ax, by - ay
        t = (
            0.0
            if dx == dy == 0
            else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
        )
        best = min(best, math.hypot(x - (ax + t * dx), y - (ay + t * dy)))
    return best


def main() -> int:
    path = sys.argv[1]
    box = None
    if len(sys.argv) > 2:
        for _, el in ElementTree.iterparse(sys.argv[2]):
            if el.tag == "location":
                box = [float(v) for v in el.get("origBoundary").split(",")]
                break
    counts: Counter[str] = Counter()
    roads: dict[str, list[list[tuple[float, float]]]] = {}
    cubes: dict[str, list[tuple[float, float]]] = defaultdict(list)
    fixes: list[tuple[float, float]] = []
    problems: list[str] = []
    topics: set[str] = set()
    with open(path, "rb") as f:
        reader = make_reader(f)
        decoders = DecoderFactory()
        for schema, channel, message in reader.iter_messages():
            topics.add(channel.topic)
            if schema is None or schema.encoding != "protobuf":
                continue
            decoded = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            name = decoded.DESCRIPTOR.full_name
            if name != schema.name or name not in OFFICIAL:
                problems.append(f"{channel.topic}: decoded {name}, schema {schema.name}")
                continue
            official = OFFICIAL[name].FromString(message.data)
            if official.SerializeToString(deterministic=True) != decoded.SerializeToString(
                deterministic=True
            ):
                problems.append(f"{channel.topic}: the official schema reads the message differently")
            counts[name] += 1
            if name == "foxglove.SceneUpdate":
                run = channel.topic.split("/")[2]
                for e in official.entities:
                    if e.id == "road":
                        roads[run] = [[(p.x, p.y) for p in line.points] for line in e.lines]
                    for c in e.cubes:
                        cubes[run].append((c.pose.position.x, c.pose.position.y))
            elif name == "foxglove.LocationFix":
                fixes.append((official.longitude, official.latitude))
    worst = 0.0
    for run, centres in cubes.items():
        if run not in roads:
            problems.append(f"run {run}: no road entity")
            continue
        for x, y in centres:
            d = min(distance_to_polyline(x, y, line) for line in roads[run])
            worst = max(worst, d)
    if worst > 0.5:
        problems.append(f"a box lies {worst:.3f} m off the lane shapes")
    outside = [p for p in fixes if box and not (box[0] <= p[0] <= box[2] and box[1] <= p[1] <= box[3])]
    if outside:
        problems.append(f"{len(outside)} LocationFix outside the net's box, e.g. {outside[0]}")
    summary = {
        "counts": dict(counts),
        "boxes": sum(len(c) for c in cubes.values()),
        "worst_box_off_lane_m": worst,
        "fixes": len(fixes),
        "box": box,
        "topics": sorted(topics),
        "problems": problems,
    }
    print(json.dumps(summary))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
