"""Builds SUMO networks from plain node and edge files with the packaged ``netconvert``.

``python -m platoon_bridge.nets PREFIX...`` turns ``PREFIX.nod.xml`` and ``PREFIX.edg.xml``
(and ``PREFIX.con.xml``, lane-to-lane connections, where there is one) into
``PREFIX.net.xml``. The generated networks are committed beside their sources; this is the
script that regenerates them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import sumo  # before libsumo: it points SUMO_HOME at the package that has bin/


def sumo_binary(name: str) -> str:
    """Path of a SUMO tool (``sumo``, ``sumo-gui``, ``netconvert``) in the pip package."""
    path = Path(sumo.SUMO_HOME) / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is eclipse-sumo installed in this environment?")
    return str(path)


def build(*, prefix: Path) -> Path:
    out = prefix.with_suffix(".net.xml")
    tmp = out.with_name(out.name + ".partial")
    cmd = [
        sumo_binary("netconvert"),
        "--node-files",
        str(prefix.with_suffix(".nod.xml")),
        "--edge-files",
        str(prefix.with_suffix(".edg.xml")),
        "--output-file",
        str(tmp),
        "--no-turnarounds",
        "true",
    ]
    if prefix.with_suffix(".con.xml").exists():
        cmd += ["--connection-files", str(prefix.with_suffix(".con.xml"))]
    subprocess.run(
        cmd, check=True, capture_output=True, timeout=120, env={**os.environ, "SUMO_HOME": sumo.SUMO_HOME}
    )
    tmp.replace(out)
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m platoon_bridge.nets PREFIX [PREFIX...]", file=sys.stderr)
        return 2
    for a in args:
        print(build(prefix=Path(a)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


_LOCATION = re.compile(r"<location\s([^>]*)/?>", re.DOTALL)
_ATTR = re.compile(r'(\w+)="([^"]*)"')


def geo_reference(net: str) -> dict[str, Any] | None:
    """The net's ``<location>`` when it has a projection (``projParameter`` other than "!"):
    the PROJ string, the network offset and the WGS84 bounding box. Read from the head of the
    file, where netconvert writes it."""
    with open(net, encoding="utf-8", errors="replace") as f:
        head = f.read(1 << 16)
    m = _LOCATION.search(head)
    if not m:
        return None
    attrs = dict(_ATTR.findall(m.group(1)))
    proj = attrs.get("projParameter", "!")
    if proj == "!":
        return None
    return {
        "proj": proj,
        "net_offset": [float(v) for v in attrs.get("netOffset", "0,0").split(",")],
        "bounds": [float(v) for v in attrs.get("origBoundary", "0,0,0,0").split(",")],
    }
