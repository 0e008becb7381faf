"""A Foxglove WebSocket client for tests/foxglove.rs: connects to ``cosim --live``, subscribes
to run 0's scene and decodes the updates it receives with the official Foxglove schemas.

Usage: python foxglove_live.py PORT TOPIC COUNT — prints the number of SceneUpdates received
and the number of boxes in the last one, as JSON.
"""

from __future__ import annotations

import json
import struct
import sys
import time

from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from websockets.sync.client import connect


def main() -> int:
    port, topic, want = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    got, boxes = 0, 0
    with connect(
        f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], proxy=None, open_timeout=10
    ) as ws:
        deadline = time.monotonic() + 60
        subscribed = False
        while got < want and time.monotonic() < deadline:
            frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise" and not subscribed:
                    for ch in msg["channels"]:
                        if ch["topic"] == topic:
                            assert ch["schemaName"] == "foxglove.SceneUpdate", ch["schemaName"]
                            ws.send(
                                json.dumps(
                                    {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ch["id"]}]}
                                )
                            )
                            subscribed = True
                continue
            op, sub, _log_time = struct.unpack_from("<BIQ", frame)
            if op == 1 and sub == 1:
                update = SceneUpdate.FromString(frame[13:])
                got += 1
                boxes = sum(len(e.cubes) for e in update.entities)
    print(json.dumps({"received": got, "boxes": boxes, "subscribed": subscribed}))
    return 0 if got >= want else 1


if __name__ == "__main__":
    sys.exit(main())
