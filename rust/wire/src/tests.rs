use super::*;
use proptest::prelude::*;
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/wire")
}

/// The messages the fixtures hold (also described in the `.json` files for Python).
fn example_state() -> State {
    State {
        seq: 42,
        run: 3,
        time: 4.2,
        position: vec![1234.5, 1190.25, -3.0],
        speed: vec![35.0, 34.5, 0.0],
        gap: vec![f64::NAN, 39.25, 1e-3],
        x: vec![2025.75, 2029.5, f64::NAN],
        y: vec![2470.25, 2459.5, f64::NAN],
        heading: vec![-1.25, 0.5, f64::NAN],
        lon: vec![13.582467605236126, 13.618022986957952, f64::NAN],
        lat: vec![52.29134505508259, 52.32030343335384, f64::NAN],
        between: vec![0, 0, 2],
        flags: vec![0, flags::CLIPPED, flags::COLLIDED | flags::TELEPORTED],
        link: None,
    }
}

/// The state of the version-3 fixture: [`example_state`] with the link outcomes of an ns-3
/// channel (follower 1 received its beacon, follower 2 lost it).
fn example_state_v3() -> State {
    State {
        link: Some(LinkOutcomes {
            received: vec![1, 1, 0],
            rssi_dbm: vec![f64::NAN, -81.25, f64::NAN],
            distance_m: vec![f64::NAN, 44.25, 1193.25],
        }),
        ..example_state()
    }
}

/// The state of the version-1 fixture: [`example_state`] without the world geometry.
fn example_state_v1() -> State {
    let e = example_state();
    State {
        x: vec![f64::NAN; 3],
        y: vec![f64::NAN; 3],
        heading: vec![f64::NAN; 3],
        lon: vec![f64::NAN; 3],
        lat: vec![f64::NAN; 3],
        ..e
    }
}

fn example_command() -> Command {
    Command {
        seq: 42,
        run: 3,
        speed: vec![f64::NAN, 34.75, 0.5],
        accel: Vec::new(),
        theta: vec![1, 0, 1],
    }
}

/// A command with accelerations for the CC followers the controller commands (version 3).
fn example_command_v3() -> Command {
    Command {
        accel: vec![f64::NAN, -1.25, 0.375],
        ..example_command()
    }
}

fn same_state(a: &State, b: &State) -> bool {
    let eq = |x: &[f64], y: &[f64]| {
        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
    };
    a.seq == b.seq
        && a.run == b.run
        && a.time.to_bits() == b.time.to_bits()
        && eq(&a.position, &b.position)
        && eq(&a.speed, &b.speed)
        && eq(&a.gap, &b.gap)
        && eq(&a.x, &b.x)
        && eq(&a.y, &b.y)
        && eq(&a.heading, &b.heading)
        && eq(&a.lon, &b.lon)
        && eq(&a.lat, &b.lat)
        && a.between == b.between
        && a.flags == b.flags
        && match (&a.link, &b.link) {
            (None, None) => true,
            (Some(x), Some(y)) => {
                x.received == y.received
                    && eq(&x.rssi_dbm, &y.rssi_dbm)
                    && eq(&x.distance_m, &y.distance_m)
            }
            _ => false,
        }
}

/// Version 3 carries the link outcomes, and reads back bit for bit; its JSON (the recording's)
/// writes NaN as null and reads it back as NaN.
#[test]
fn version_3_fixture_carries_the_link_outcomes() {
    let raw = std::fs::read(fixtures().join("state-v3.bin")).unwrap();
    let s = State::decode(&raw).unwrap();
    assert!(same_state(&s, &example_state_v3()), "{s:?}");
    assert_eq!(example_state_v3().encode().unwrap(), raw);
    assert_eq!(u16::from_le_bytes([raw[4], raw[5]]), 3);
    let json = serde_json::to_value(example_state_v3()).unwrap();
    assert!(json["link"]["rssi_dbm"][0].is_null());
    let link: LinkOutcomes = serde_json::from_value(json["link"].clone()).unwrap();
    let back = State {
        link: Some(link),
        ..example_state()
    };
    assert!(same_state(&back, &example_state_v3()));
    // Without link outcomes a state is still written as version 2.
    assert_eq!(
        u16::from_le_bytes(example_state().encode().unwrap()[4..6].try_into().unwrap()),
        2
    );
}

#[test]
fn fixtures_decode_to_the_documented_messages() {
    let s = State::decode(&std::fs::read(fixtures().join("state-v2.bin")).unwrap()).unwrap();
    assert!(same_state(&s, &example_state()), "{s:?}");
    let c = Command::decode(&std::fs::read(fixtures().join("command-v2.bin")).unwrap()).unwrap();
    assert_eq!(c.theta, example_command().theta);
    assert!(c.speed[0].is_nan() && c.speed[1..] == example_command().speed[1..]);
    // And encoding is byte-stable: the fixtures are what this build writes.
    assert_eq!(
        example_state().encode().unwrap(),
        std::fs::read(fixtures().join("state-v2.bin")).unwrap()
    );
    assert_eq!(
        example_command().encode().unwrap(),
        std::fs::read(fixtures().join("command-v2.bin")).unwrap()
    );
}

/// Version-1 messages (and recordings) still decode: the same fields, the world geometry NaN.
#[test]
fn version_1_fixtures_still_decode() {
    let s = State::decode(&std::fs::read(fixtures().join("state-v1.bin")).unwrap()).unwrap();
    assert!(same_state(&s, &example_state_v1()), "{s:?}");
    let c = Command::decode(&std::fs::read(fixtures().join("command-v1.bin")).unwrap()).unwrap();
    assert_eq!(c.theta, example_command().theta);
    let mut v4 = std::fs::read(fixtures().join("state-v2.bin")).unwrap();
    v4[4..6].copy_from_slice(&4u16.to_le_bytes());
    assert_eq!(State::decode(&v4), Err(WireError::Version { got: 4 }));
}

/// The scene message of the fixture: a two-follower platoon on a package network.
fn example_scene() -> crate::SceneMessage {
    use crate::{Member, Scene, SceneMessage, VehicleType};
    SceneMessage {
        steps: 200,
        run: 3,
        scene: Scene {
            net: "sumo:tools/game/highway/highway.net.xml".into(),
            routes: vec!["traffic.rou.xml".into()],
            additional: vec![],
            route: vec!["e1".into(), "e2".into()],
            depart_pos: 200.0,
            depart_lane: 1,
            lane_changes: crate::LaneChanges::Strategic,
            begin: 30.0,
            step_length: 0.5,
            respect_limits: true,
            vtype: VehicleType {
                accel: 2.6,
                decel: 4.5,
                max_speed: 40.0,
            },
            options: vec!["--lateral-resolution".into(), "0.8".into()],
            seed: 7,
            members: vec![
                Member {
                    id: "leader".into(),
                    length: 5.0,
                    min_gap: 0.0,
                    start_gap: None,
                },
                Member {
                    id: "f1".into(),
                    length: 4.5,
                    min_gap: 2.0,
                    start_gap: Some(102.0),
                },
                Member {
                    id: "f2".into(),
                    length: 12.0,
                    min_gap: 2.5,
                    start_gap: Some(102.5),
                },
            ],
            leader_driven_by_sumo: false,
            world: true,
            depart_speed: 25.0,
            channel: Some(crate::Ns3Channel {
                propagation: "3gpp-v2v-urban".into(),
                fading: false,
                tx_power_dbm: 17.5,
                data_rate_mbps: 4.5,
                beacon_bytes: 300,
                interferers: 12,
                antenna_height_m: 1.75,
                seed: 9,
            }),
            plexe: Some(vec![
                crate::PlexeFollower {
                    controller: 2,
                    parameters: vec![("ccc1".into(), 0.5), ("ccxi".into(), 1.0)],
                    engine_lag: 0.5,
                    links: vec![0],
                    vtype: vec![],
                    commanded: false,
                },
                crate::PlexeFollower {
                    controller: 4,
                    parameters: vec![("ccph".into(), 0.5)],
                    engine_lag: 0.4,
                    links: vec![1],
                    vtype: vec![("lambda".into(), 0.1)],
                    commanded: false,
                },
                crate::PlexeFollower {
                    controller: 1,
                    parameters: vec![],
                    engine_lag: 0.5,
                    links: vec![],
                    vtype: vec![],
                    commanded: true,
                },
            ]),
        },
        batch: vec![],
    }
}

/// The scene fixture is the message this build writes, and reads back to it.
#[test]
fn the_scene_fixture_is_the_scene_message() {
    let text = std::fs::read_to_string(fixtures().join("scene-v1.json")).unwrap();
    let m: crate::SceneMessage = serde_json::from_str(&text).unwrap();
    assert_eq!(m, example_scene());
    assert_eq!(
        text,
        serde_json::to_string_pretty(&example_scene()).unwrap() + "\n"
    );
}

fn contract_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bridge/platoon_bridge/contract.json")
}

/// The contract file the bridge reads is what these constants generate (regenerate with
/// the command below after changing one).
#[test]
fn the_bridge_contract_file_is_current() {
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(contract_file()).unwrap()).unwrap();
    assert_eq!(file, crate::contract_json());
    // Placeholders are the only variable part of a key.
    assert_eq!(crate::keys::state("r7"), "platoon/r7/state");
}

/// `cargo test -p platoon-wire -- --ignored regenerate_fixtures` rewrites the fixtures of this
/// version. The version-1 fixtures (`state-v1.*`, `command-v1.*`) were written by the version-1
/// build and stay as they are: they are what old recordings and bridges hold.
#[test]
#[ignore]
fn regenerate_fixtures() {
    std::fs::create_dir_all(fixtures()).unwrap();
    std::fs::write(
        fixtures().join("scene-v1.json"),
        serde_json::to_string_pretty(&example_scene()).unwrap() + "\n",
    )
    .unwrap();
    std::fs::write(
        contract_file(),
        serde_json::to_string_pretty(&crate::contract_json()).unwrap() + "\n",
    )
    .unwrap();
    std::fs::write(
        fixtures().join("state-v2.bin"),
        example_state().encode().unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("command-v2.bin"),
        example_command().encode().unwrap(),
    )
    .unwrap();
    std::fs::write(fixtures().join("batch-v2.bin"), example_batch()).unwrap();
    std::fs::write(
        fixtures().join("state-v3.bin"),
        example_state_v3().encode().unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("state-v3.json"),
        serde_json::to_string_pretty(&example_state_v3()).unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("state-v2.json"),
        serde_json::to_string_pretty(&example_state()).unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("command-v2.json"),
        serde_json::to_string_pretty(&example_command()).unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("command-v3.bin"),
        example_command_v3().encode().unwrap(),
    )
    .unwrap();
    std::fs::write(
        fixtures().join("command-v3.json"),
        serde_json::to_string_pretty(&example_command_v3()).unwrap(),
    )
    .unwrap();
}

/// The batch fixture: the state fixture's message for runs 3 and 4 (version 2 and 1), in
/// that order.
fn example_batch() -> Vec<u8> {
    let second = State {
        run: 4,
        ..example_state_v1()
    };
    let parts = [example_state().encode().unwrap(), second.encode_v1()];
    encode_batch(42, &parts)
}

impl State {
    /// This state in wire version 1 (what the bridge sends for runs without views).
    fn encode_v1(&self) -> Vec<u8> {
        let v2 = self.encode().unwrap();
        let n = self.position.len();
        let mut out = v2[..HEADER + 16 + 24 * n].to_vec();
        out[4..6].copy_from_slice(&1u16.to_le_bytes());
        let tail = HEADER + 16 + 64 * n;
        out.extend_from_slice(&v2[tail..tail + 5 * n]);
        out.resize(state_len_in(1, n), 0);
        out
    }
}

#[test]
fn batches_carry_each_runs_message_whole_and_in_order() {
    let b = std::fs::read(fixtures().join("batch-v2.bin")).unwrap();
    assert_eq!(b, example_batch(), "the fixture is what this build writes");
    let (seq, parts) = decode_batch(&b).unwrap();
    assert_eq!((seq, parts.len()), (42, 2));
    assert!(same_state(
        &State::decode(parts[0]).unwrap(),
        &example_state()
    ));
    let second = State::decode(parts[1]).unwrap();
    assert!(same_state(
        &second,
        &State {
            run: 4,
            ..example_state_v1()
        }
    ));
    // Commands too, and the empty batch.
    let c = example_command().encode().unwrap();
    let two = encode_batch(7, &[c.clone(), c.clone()]);
    let (_, parts) = decode_batch(&two).unwrap();
    assert_eq!(
        Command::decode(parts[1]).unwrap().theta,
        example_command().theta
    );
    let empty = encode_batch(9, &[]);
    assert_eq!(decode_batch(&empty).unwrap(), (9, vec![]));
    // Truncated, padded or of another kind: a reason, never a panic.
    for cut in [b.len() - 1, b.len() - 200, 30, 24] {
        assert!(
            matches!(decode_batch(&b[..cut]), Err(WireError::Batch { .. })),
            "{cut}"
        );
    }
    let mut long = b.clone();
    long.extend_from_slice(&[0; 8]);
    assert!(matches!(decode_batch(&long), Err(WireError::Batch { .. })));
    assert!(matches!(decode_batch(&c), Err(WireError::Kind { .. })));
    assert!(matches!(State::decode(&b), Err(WireError::Kind { .. })));
}

#[test]
fn malformed_messages_are_rejected_with_a_reason() {
    let good = example_state().encode().unwrap();
    let mut bad = good.clone();
    bad[0] = b'X';
    assert!(matches!(State::decode(&bad), Err(WireError::Magic(_))));
    let mut bad = good.clone();
    bad[4] = 9;
    assert_eq!(State::decode(&bad), Err(WireError::Version { got: 9 }));
    assert!(matches!(
        Command::decode(&good),
        Err(WireError::Kind { .. })
    ));
    assert!(matches!(
        State::decode(&good[..good.len() - 8]),
        Err(WireError::Length { .. })
    ));
    assert!(matches!(
        State::decode(&good[..10]),
        Err(WireError::Short { .. })
    ));
    let mut ragged = example_state();
    ragged.flags.pop();
    assert_eq!(ragged.encode(), Err(WireError::Ragged));
}

proptest! {
    #[test]
    fn state_round_trips(n in 0usize..40, seq in any::<u64>(), run in any::<u32>(), seed in prop::collection::vec(any::<f64>(), 120), f in any::<u8>()) {
        let s = State {
            seq, run, time: seed[0],
            position: (0..n).map(|i| seed[i % 120]).collect(),
            speed: (0..n).map(|i| seed[(i + 40) % 120]).collect(),
            gap: (0..n).map(|i| seed[(i + 80) % 120]).collect(),
            x: (0..n).map(|i| seed[(i + 7) % 120]).collect(),
            y: (0..n).map(|i| seed[(i + 17) % 120]).collect(),
            heading: (0..n).map(|i| seed[(i + 27) % 120]).collect(),
            lon: (0..n).map(|i| seed[(i + 37) % 120]).collect(),
            lat: (0..n).map(|i| seed[(i + 47) % 120]).collect(),
            between: (0..n as u32).collect(),
            flags: vec![f; n],
            // Odd flags: with link outcomes (version 3).
            link: (f % 2 == 1).then(|| LinkOutcomes {
                received: (0..n).map(|i| (seed[(i + 57) % 120] > 0.0) as u8).collect(),
                rssi_dbm: (0..n).map(|i| seed[(i + 67) % 120]).collect(),
                distance_m: (0..n).map(|i| seed[(i + 77) % 120]).collect(),
            }),
        };
        let back = State::decode(&s.encode().unwrap()).unwrap();
        prop_assert!(same_state(&s, &back));
    }

    /// Arbitrary bytes never panic the decoder.
    #[test]
    fn decoding_garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200), n in 0u32..5) {
        let mut b = bytes.clone();
        if b.len() >= 24 {
            b[0..4].copy_from_slice(&MAGIC);
            b[4..6].copy_from_slice(&VERSION.to_le_bytes());
            b[16..20].copy_from_slice(&n.to_le_bytes());
        }
        let _ = State::decode(&b);
        let _ = Command::decode(&b);
        let _ = decode_batch(&b);
        if b.len() >= 8 {
            b[6..8].copy_from_slice(&(Kind::Batch as u16).to_le_bytes());
        }
        let _ = decode_batch(&b);
    }
}

/// A command with accelerations is version 3 and round-trips; one without is still version 2,
/// byte for byte the version-2 fixture; the version-3 fixture is what this build writes.
#[test]
fn commands_with_accelerations_are_version_3() {
    let raw = example_command_v3().encode().unwrap();
    assert_eq!(u16::from_le_bytes([raw[4], raw[5]]), 3);
    let back = Command::decode(&raw).unwrap();
    assert!(back.accel[0].is_nan() && back.accel[1..] == example_command_v3().accel[1..]);
    assert_eq!(back.theta, example_command().theta);
    assert_eq!(
        raw,
        std::fs::read(fixtures().join("command-v3.bin")).unwrap()
    );
    let v2 = example_command().encode().unwrap();
    assert_eq!(u16::from_le_bytes([v2[4], v2[5]]), 2);
    assert!(Command::decode(&v2).unwrap().accel.is_empty());
    // An acceleration list of the wrong length is refused.
    let bad = Command {
        accel: vec![0.0; 2],
        ..example_command()
    };
    assert_eq!(bad.encode(), Err(WireError::Ragged));
}
