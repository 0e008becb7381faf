"""The contract shared with the Rust controller, read from ``contract.json``, which the Rust
wire crate generates (``rust/wire``: exit codes, state flag bits, the SUMO options the bridge
owns, the Zenoh key expressions). Nothing here is retyped from the Rust side."""

from __future__ import annotations

import json
from importlib import resources

_CONTRACT = json.loads(resources.files(__package__).joinpath("contract.json").read_text(encoding="utf-8"))

WIRE_VERSION: int = _CONTRACT["wire_version"]
COMMAND_VERSION: int = _CONTRACT["command_version"]
NS3_PROPAGATION: list[str] = _CONTRACT["ns3_propagation"]
NS3_RATES: list[float] = _CONTRACT["ns3_rates"]
EXIT: dict[str, int] = _CONTRACT["exit_codes"]
FLAGS: dict[str, int] = _CONTRACT["flags"]
MOTION: dict[str, int] = _CONTRACT["motion"]
BRIDGE_SUMO_OPTIONS: frozenset[str] = frozenset(_CONTRACT["bridge_sumo_options"])


def key(name: str, **parts: str) -> str:
    """The key expression ``name`` with its placeholders (``run``, ``pool``, ``worker``) filled."""
    return _CONTRACT["keys"][name].format(**parts)
