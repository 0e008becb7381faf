"""The scene as the controller sends it (the Rust ``SceneMessage``'s ``scene``, rust/wire):
what SUMO must load and whom to insert, read once per run by :mod:`platoon_bridge.scene`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .ns3channel import Ns3Config
from .plexe import PlexeFollower


@dataclass(frozen=True)
class Member:
    vid: str
    length: float
    min_gap: float
    # The gap to the member ahead at insertion: min_gap at rest, min_gap + h v in motion.
    start_gap: float | None = None


@dataclass(frozen=True)
class SceneConfig:
    """The scene, as the controller sends it (validated on the Rust side)."""

    net: str
    route: list[str]
    members: list[Member]
    step_length: float
    depart_pos: float
    seed: int
    routes: list[str] = field(default_factory=list)
    additional: list[str] = field(default_factory=list)
    depart_lane: int = 0
    lane_changes: str = "off"
    begin: float = 0.0
    respect_limits: bool = False
    vtype: dict[str, float] = field(default_factory=dict)
    options: list[str] = field(default_factory=list)
    leader_driven_by_sumo: bool = False
    # Report the world geometry (version-2 states and the geometry message).
    world: bool = False
    # Every member's speed at insertion: 0 at rest, the leader's initial speed in motion.
    depart_speed: float = 0.0
    # The bridge's own channel (ns-3), when the scene's losses come from it.
    channel: Ns3Config | None = None
    # The followers' Plexe presets on SUMO's CC model (sumo.actuator = "plexe"), or None.
    plexe: list[PlexeFollower] | None = None

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SceneConfig:
        members = [
            Member(
                vid=m["id"],
                length=float(m["length"]),
                min_gap=float(m["min_gap"]),
                start_gap=None if m.get("start_gap") is None else float(m["start_gap"]),
            )
            for m in d["members"]
        ]
        return cls(
            net=d["net"],
            route=list(d["route"]),
            members=members,
            step_length=float(d["step_length"]),
            depart_pos=float(d["depart_pos"]),
            seed=int(d["seed"]),
            routes=list(d.get("routes", [])),
            additional=list(d.get("additional", [])),
            depart_lane=int(d.get("depart_lane", 0)),
            lane_changes=str(d.get("lane_changes", "off")),
            begin=float(d.get("begin", 0.0)),
            respect_limits=bool(d.get("respect_limits", False)),
            vtype=dict(d.get("vtype", {})),
            options=list(d.get("options", [])),
            leader_driven_by_sumo=bool(d.get("leader_driven_by_sumo", False)),
            world=bool(d.get("world", False)),
            depart_speed=float(d.get("depart_speed", 0.0)),
            channel=Ns3Config.from_json(d["channel"]) if d.get("channel") else None,
            plexe=[PlexeFollower.from_json(f) for f in d["plexe"]] if d.get("plexe") else None,
        )
