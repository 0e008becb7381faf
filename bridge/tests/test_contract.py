"""The bridge reads its side of the contract from ``contract.json``, which the Rust wire crate
generates and checks (``rust/wire/src/tests.rs``): exit codes, flag bits, the SUMO options the
bridge owns and the key expressions are the Rust ones, not retyped copies."""

import json
from pathlib import Path

from platoon_bridge import link, scene, wire

CONTRACT = json.loads((Path(__file__).resolve().parents[1] / "platoon_bridge" / "contract.json").read_text())


def test_exit_codes_and_flags_are_the_contracts():
    codes = CONTRACT["exit_codes"]
    assert (link.EXIT_OK, link.EXIT_PROTOCOL, link.EXIT_GONE, link.EXIT_TIMEOUT, link.EXIT_SCENE) == (
        codes["ok"],
        codes["protocol"],
        codes["gone"],
        codes["timeout"],
        codes["scene"],
    )
    assert len(set(codes.values())) == len(codes)
    flags = CONTRACT["flags"]
    assert (wire.COLLIDED, wire.TELEPORTED, wire.CLIPPED, wire.MISSING) == (
        flags["collided"],
        flags["teleported"],
        flags["clipped"],
        flags["missing"],
    )
    assert wire.VERSION == CONTRACT["wire_version"]


def test_options_and_keys_are_the_contracts():
    assert frozenset(CONTRACT["bridge_sumo_options"]) == scene.BRIDGE_OPTIONS
    assert "--step-length" in scene.BRIDGE_OPTIONS
    assert wire.state_key("r9") == "platoon/r9/state"
    assert wire.command_key("r9") == CONTRACT["keys"]["command"].replace("{run}", "r9")
    assert wire.scene_key("r9") == CONTRACT["keys"]["scene"].replace("{run}", "r9")
    assert wire.pool_next_key("p", "w1") == "platoon/pool/p/workers/w1/next"
    assert wire.pool_worker_key("p", "w1") == "platoon/pool/p/workers/w1"
    assert wire.pool_coordinator_key("p") == "platoon/pool/p/coordinator"
    assert wire.timing_key("r9") == "platoon/r9/timing"
    assert wire.bridge_alive_key("r9") == "platoon/r9/alive/bridge"
    assert wire.controller_alive_key("r9") == "platoon/r9/alive/controller"
