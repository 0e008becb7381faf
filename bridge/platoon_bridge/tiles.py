"""Disjoint copies of a scene, for batched runs (``platoon cosim --batch B``).

One SUMO steps the B runs of a batch together, run ``j`` of the batch on copy ``j`` of the
scene: the network with every edge, junction and traffic-light id prefixed ``r<j>_`` and the
geometry moved ``j`` spacings up the y axis (``netconvert --prefix --offset.y``, the copies then
merged by ``netconvert``), and the scene's route, background-traffic and additional files with
every id they define and every edge, lane, route, type, detector, stop and traffic light they
name given the same prefix. Copies share nothing: no edge of one leads to another, and the
spacing is the net's height plus a kilometre, so not even a detector's or a camera's reach
crosses. The platoon of run ``j`` is inserted on copy ``j`` with its ids prefixed the same way.

The tiled files are cached, keyed by the content of the scene's files (``$PLATOON_CACHE``, or
``~/.cache/platoon``): the prefixed copies once per copy index, the merged net once per B.
Files are written under a temporary name and renamed, so workers that build the same file at
once agree.
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import sumo

from .nets import sumo_binary

# Bump when the tiling or the rewriting changes: old cache entries are then not used.
LAYOUT = "1"
SPACING_MARGIN_M = 1000.0

# Attributes naming one edge, lane, junction, route, type or object of the scene; and those
# naming several, separated by spaces.
_ONE = {
    "route",
    "from",
    "to",
    "edge",
    "lane",
    "tl",
    "busStop",
    "containerStop",
    "parkingArea",
    "chargingStation",
    "trainStop",
    "fromTaz",
    "toTaz",
    "fromJunction",
    "toJunction",
    "junction",
    "arrivalEdge",
}
_MANY = {"edges", "via", "lanes", "vTypes", "routes"}
# Elements whose ``type`` is a vehicle type (elsewhere, e.g. ``tlLogic``, it is not an id).
_TYPED = {"vehicle", "flow", "trip", "person", "personFlow", "container", "containerFlow"}
# SUMO's own types, which every copy shares.
_BUILTIN = re.compile(r"^DEFAULT_\w+TYPE$")


def prefix(j: int) -> str:
    """The id prefix of copy ``j``."""
    return f"r{j}_"


def prefixed(p: str, name: str) -> str:
    """``name`` in the copy of prefix ``p``: junction-internal edges and lanes (``:j_0_0``)
    keep their colon in front."""
    if name.startswith(":"):
        return ":" + p + name[1:]
    return p + name


def cache_dir() -> Path:
    root = os.environ.get("PLATOON_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "platoon")
    return Path(root) / "tiles"


def _digest(*paths: str) -> str:
    h = hashlib.sha256(LAYOUT.encode())
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:20]


def _atomic(out: Path, write) -> Path:
    """``write(tmp)`` then ``tmp`` renamed to ``out``, unless ``out`` is there already."""
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.name}.{os.getpid()}.partial")
    try:
        write(tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _netconvert(args: list[str], out: Path) -> None:
    cmd = [sumo_binary("netconvert"), *args, "--offset.disable-normalization", "true", "-o", str(out)]
    done = subprocess.run(
        cmd,
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "SUMO_HOME": sumo.SUMO_HOME},
    )
    if done.returncode != 0:
        raise RuntimeError(f"netconvert failed ({' '.join(cmd)}): {done.stderr.strip()[-2000:]}")


def spacing(net: str) -> float:
    """How far apart the copies are [m]: the net's height plus a margin, in whole kilometres."""
    with open(net, encoding="utf-8", errors="replace") as f:
        head = f.read(1 << 16)
    m = re.search(r'convBoundary="([^"]*)"', head)
    if not m:
        raise RuntimeError(f"{net}: no convBoundary in the net's <location>")
    _, ymin, _, ymax = (float(v) for v in m.group(1).split(","))
    return 1000.0 * -(-(ymax - ymin + SPACING_MARGIN_M) // 1000.0)


@dataclass(frozen=True)
class Tiles:
    """The files of B copies of a scene, for one SUMO."""

    net: str
    routes: list[str]
    additional: list[str]
    spacing: float


def tiled(net: str, routes: list[str], additional: list[str], copies: int) -> Tiles:
    """The scene's net (``net``, a resolved path) with ``copies`` disjoint copies, and each of
    the route and additional files once per copy (copy 0's first), built or taken from the
    cache."""
    key = _digest(net)
    base = cache_dir() / key
    gap = spacing(net)

    def copy(j: int) -> Path:
        return _atomic(
            base / f"copy-{j}.net.xml",
            lambda tmp: _netconvert(
                ["-s", net, "--prefix", prefix(j), "--offset.y", repr(j * gap)],
                tmp,
            ),
        )

    parts = [str(copy(j)) for j in range(copies)]
    merged = _atomic(base / f"tiled-{copies}.net.xml", lambda tmp: _netconvert(["-s", ",".join(parts)], tmp))

    def rewritten(files: list[str]) -> list[str]:
        keys = [_digest(f) for f in files]  # each file read once, whatever the copies
        return [_rewritten(f, key, j) for j in range(copies) for f, key in zip(files, keys)]

    return Tiles(net=str(merged), routes=rewritten(routes), additional=rewritten(additional), spacing=gap)


def _rewritten(path: str, key: str, j: int) -> str:
    """The route or additional file ``path`` (of content digest ``key``) for copy ``j``, cached."""
    out = cache_dir() / key / f"{prefix(j)}{Path(path).name}"
    return str(_atomic(out, lambda tmp: rewrite(path, prefix(j), tmp)))


def rewrite(path: str, p: str, out: Path) -> None:
    """Writes ``path`` with every id it defines and every scene object it names prefixed ``p``;
    output files (``file``) go to a name of their own per copy."""
    tree = ET.parse(path)
    for el in tree.iter():
        a = el.attrib
        if "id" in a and el.tag not in ("param", "location") and not _BUILTIN.match(a["id"]):
            a["id"] = prefixed(p, a["id"])
        for name in _ONE & a.keys():
            a[name] = prefixed(p, a[name])
        for name in _MANY & a.keys():
            a[name] = " ".join(n if _BUILTIN.match(n) else prefixed(p, n) for n in a[name].split())
        if el.tag in _TYPED and "type" in a and not _BUILTIN.match(a["type"]):
            a["type"] = prefixed(p, a["type"])
        if "file" in a and el.tag != "include":
            f = Path(a["file"])
            a["file"] = str(f.with_name(p + f.name))
    tree.write(out, encoding="UTF-8", xml_declaration=True)
