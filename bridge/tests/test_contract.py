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


def test_the_scene_fixture_is_read_as_the_rust_side_wrote_it():
    """``tests/fixtures/wire/scene-v1.json`` is the Rust ``SceneMessage`` (rust/wire): every
    field arrives in ``SceneConfig`` with its value."""
    from platoon_bridge.scene import SceneConfig

    msg = json.loads(
        (Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "wire" / "scene-v1.json").read_text()
    )
    d = msg["scene"]
    c = SceneConfig.from_json(d)
    assert (msg["steps"], msg["run"]) == (200, 3)
    assert c.net == d["net"] and c.routes == d["routes"] and c.additional == d["additional"]
    assert c.route == d["route"] and c.depart_pos == d["depart_pos"] and c.depart_lane == d["depart_lane"]
    assert c.begin == d["begin"] and c.step_length == d["step_length"] and c.seed == d["seed"]
    assert c.respect_limits == d["respect_limits"] and c.options == d["options"]
    assert c.vtype == d["vtype"] and set(c.vtype) == {"accel", "decel", "max_speed"}
    assert c.leader_driven_by_sumo == d["leader_driven_by_sumo"]
    assert [(m.vid, m.length, m.min_gap) for m in c.members] == [
        (m["id"], m["length"], m["min_gap"]) for m in d["members"]
    ]
    ch, want = c.channel, d["channel"]
    assert ch is not None
    assert (ch.propagation, ch.fading, ch.tx_power_dbm, ch.data_rate_mbps) == (
        want["propagation"],
        want["fading"],
        want["tx_power_dbm"],
        want["data_rate_mbps"],
    )
    assert (ch.beacon_bytes, ch.interferers, ch.antenna_height_m, ch.seed) == (
        want["beacon_bytes"],
        want["interferers"],
        want["antenna_height_m"],
        want["seed"],
    )
    assert set(want) == set(ch.__dataclass_fields__)
    # The followers' presets on SUMO's CC model: every field read, as written.
    assert c.plexe is not None and len(c.plexe) == len(d["plexe"])
    for f, w in zip(c.plexe, d["plexe"], strict=True):
        assert (f.controller, f.engine_lag, f.links) == (w["controller"], w["engine_lag"], w["links"])
        assert f.commanded == w["commanded"]
        assert f.parameters == [tuple(kv) for kv in w["parameters"]]
        assert f.vtype == [tuple(kv) for kv in w["vtype"]]
        assert set(w) == set(f.__dataclass_fields__)
    # Every field of the message is one SceneConfig reads.
    assert set(d) == {f for f in SceneConfig.__dataclass_fields__ if f != "members"} | {"members"}
