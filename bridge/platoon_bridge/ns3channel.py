"""ns-3 802.11p as the platoon's channel (``[channels] model = "ns3"``).

Every platoon member (the leader first) is an ns-3 node with an 802.11p radio (10 MHz at
5.9 GHz, ad hoc MAC, no IP stack) at its SUMO position; ``interferers`` more nodes stand at the
nearest other SUMO vehicles. Round ``k`` is the interval ``[k Ts, (k+1) Ts)`` of ns-3 time:
every node is moved to its position of step ``k``, sends one broadcast beacon of ``beacon_bytes``
at ``k Ts + U(0, Ts/2)`` (its own jitter, so that the beacons contend for the medium as real
ones do), and the round is simulated to its end. Member ``i``'s link outcome ``theta_i(k)`` is
whether its radio decoded the beacon that member ``i-1`` sent in round ``k`` (the frame's
packet id names its sender and round, so a beacon deferred into the next round is not counted
there), with the beacon's received power.

One :class:`Medium` serves one SUMO: a channel of its own per copy of a batch (each with its
own nodes and its own ``YansWifiChannel``, so copies cannot interfere), every random stream of
a copy assigned from its run number (``AssignStreams`` on the devices, the channel and the
jitter), so a run's losses depend on the seed and the run alone, not on the worker, the batch or
what ran before it. ``from ns import ns`` takes 17–19 s (cppyy loads every module): it is done
once per process, at the first scene that needs it (:func:`load`).
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from typing import Any

from . import contract

MISSING = contract.FLAGS["missing"]

_ns: Any = None

# Streams per copy: the wifi devices of up to a few hundred nodes take a handful each, the
# channel's propagation chain a few, the jitter one.
STREAMS_PER_RUN = 1 << 16

PROPAGATION: tuple[str, ...] = tuple(contract.NS3_PROPAGATION)

# 802.11p's OFDM rates on a 10 MHz channel [Mb/s].
RATES: tuple[float, ...] = tuple(contract.NS3_RATES)

_CPP = r"""
#include <map>
#include <vector>
namespace platoon_ns3 {
using namespace ns3;

struct Heard { uint32_t receiver; uint32_t sender; uint64_t round; double rssi; };

// One copy's channel: nodes, radios, the beacons' senders by packet id, what was heard.
class Copy {
  public:
    NodeContainer nodes;
    NetDeviceContainer devices;
    std::map<uint64_t, std::pair<uint32_t, uint64_t>> sent;  // packet uid -> (sender, round)
    std::vector<Heard> heard;
    Ptr<UniformRandomVariable> jitter;
    uint32_t bytes = 200;

    static void OnRx(Copy* self, uint32_t receiver, Ptr<const Packet> p, uint16_t, WifiTxVector,
                     MpduInfo, SignalNoiseDbm sn, uint16_t) {
        auto it = self->sent.find(p->GetUid());
        if (it == self->sent.end()) return;
        self->heard.push_back(Heard{receiver, it->second.first, it->second.second, sn.signal});
    }

    static void Send(Copy* self, uint32_t i, uint64_t round) {
        Ptr<Packet> p = Create<Packet>(self->bytes);
        self->sent[p->GetUid()] = std::make_pair(i, round);
        self->devices.Get(i)->Send(p, Mac48Address::GetBroadcast(), 0x88DC);
    }

    Copy(uint32_t count, const std::string& propagation, double power_dbm, const std::string& mode,
         uint32_t beacon_bytes, bool fading, int64_t stream) {
        bytes = beacon_bytes;
        nodes.Create(count);
        MobilityHelper mobility;
        mobility.SetMobilityModel("ns3::ConstantPositionMobilityModel");
        mobility.Install(nodes);
        Ptr<YansWifiChannel> channel = CreateObject<YansWifiChannel>();
        channel->SetPropagationDelayModel(CreateObject<ConstantSpeedPropagationDelayModel>());
        if (propagation == "3gpp-v2v-highway" || propagation == "3gpp-v2v-urban") {
            Ptr<ThreeGppPropagationLossModel> loss;
            if (propagation == "3gpp-v2v-highway")
                loss = CreateObject<ThreeGppV2vHighwayPropagationLossModel>();
            else
                loss = CreateObject<ThreeGppV2vUrbanPropagationLossModel>();
            loss->SetAttribute("Frequency", DoubleValue(5.9e9));
            loss->SetAttribute("ShadowingEnabled", BooleanValue(true));
            loss->SetChannelConditionModel(CreateObject<AlwaysLosChannelConditionModel>());
            if (fading) loss->SetNext(CreateObject<NakagamiPropagationLossModel>());
            channel->SetPropagationLossModel(loss);
        } else if (propagation == "nakagami") {
            auto dist = CreateObject<ThreeLogDistancePropagationLossModel>();
            dist->SetNext(CreateObject<NakagamiPropagationLossModel>());
            channel->SetPropagationLossModel(dist);
        } else {
            channel->SetPropagationLossModel(CreateObject<LogDistancePropagationLossModel>());
        }
        YansWifiPhyHelper phy;
        phy.SetChannel(channel);
        phy.Set("TxPowerStart", DoubleValue(power_dbm));
        phy.Set("TxPowerEnd", DoubleValue(power_dbm));
        phy.Set("ChannelSettings", StringValue("{0, 10, BAND_5GHZ, 0}"));
        WifiHelper wifi;
        wifi.SetStandard(WIFI_STANDARD_80211p);
        wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager", "DataMode", StringValue(mode),
                                     "ControlMode", StringValue(mode), "NonUnicastMode", StringValue(mode));
        WifiMacHelper mac;
        mac.SetType("ns3::AdhocWifiMac");
        devices = wifi.Install(phy, mac, nodes);
        int64_t s = stream;
        s += WifiHelper::AssignStreams(devices, s);
        s += channel->AssignStreams(s);
        jitter = CreateObject<UniformRandomVariable>();
        jitter->SetStream(s);
        for (uint32_t i = 0; i < count; ++i) {
            Ptr<WifiNetDevice> dev = DynamicCast<WifiNetDevice>(devices.Get(i));
            dev->GetPhy()->TraceConnectWithoutContext(
                "MonitorSnifferRx", MakeBoundCallback(&Copy::OnRx, this, i));
        }
    }

    void Place(uint32_t i, double x, double y, double z) {
        nodes.Get(i)->GetObject<MobilityModel>()->SetPosition(Vector(x, y, z));
    }

    // Node i's beacon of `round`, at a uniform time in [at, at + window) [s of ns-3 time].
    void Beacon(uint32_t i, uint64_t round, double at, double window) {
        double when = at + jitter->GetValue(0.0, window);
        Simulator::Schedule(Seconds(when) - Simulator::Now(), &Copy::Send, this, i, round);
    }

    // Forgets the packet ids of rounds before `round`: their frames are all received or lost.
    void Forget(uint64_t round) {
        for (auto it = sent.begin(); it != sent.end();) {
            if (it->second.second < round) it = sent.erase(it); else ++it;
        }
        heard.clear();
    }
};

void RunUntil(double t) {
    Simulator::Stop(Seconds(t) - Simulator::Now());
    Simulator::Run();
}

void Reset(uint32_t seed) {
    Simulator::Destroy();
    RngSeedManager::SetSeed(seed);
    RngSeedManager::SetRun(1);
}
}  // namespace platoon_ns3
"""


class Ns3Unavailable(RuntimeError):
    """ns-3 cannot be imported in this Python: the run is refused with what to do."""


def load() -> Any:
    """``ns`` (``from ns import ns``) with the helpers compiled, once per process."""
    global _ns
    if _ns is not None:
        return _ns
    # cppyy prints "Failed to materialize symbols" for modules it does not need: noise for a
    # user, so its start-up chatter goes to stderr only when asked.
    quiet = not os.environ.get("PLATOON_NS3_VERBOSE")
    saved = os.dup(2) if quiet else None
    try:
        if quiet:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            os.close(devnull)
        try:
            from ns import ns  # type: ignore[import-not-found]
        except (ImportError, OSError, RuntimeError) as e:  # not installed, or cppyy failing to start
            raise Ns3Unavailable(
                f"ns-3 cannot be imported ({type(e).__name__}: {e}); "
                "run `bash tools/setup-venv.sh --with-ns3`, which installs the ns3 wheel"
            ) from None
        ns.cppyy.cppdef(_CPP)
    finally:
        if saved is not None:
            os.dup2(saved, 2)
            os.close(saved)
    _ns = ns
    return ns


@dataclass(frozen=True)
class Ns3Config:
    """``[channels]`` of ``model = "ns3"``, as the controller sends it (checked there)."""

    propagation: str = "3gpp-v2v-highway"
    tx_power_dbm: float = 20.0
    data_rate_mbps: float = 6.0
    beacon_bytes: int = 200
    interferers: int = 0
    antenna_height_m: float = 1.5
    # Nakagami fast fading on top of the 3GPP models' shadowing (which follows the pair's
    # relative position, and so hardly changes along a platoon at steady gaps).
    fading: bool = True
    seed: int = 0

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Ns3Config:
        c = cls(
            propagation=str(d["propagation"]),
            tx_power_dbm=float(d["tx_power_dbm"]),
            data_rate_mbps=float(d["data_rate_mbps"]),
            beacon_bytes=int(d["beacon_bytes"]),
            interferers=int(d["interferers"]),
            antenna_height_m=float(d["antenna_height_m"]),
            fading=bool(d["fading"]),
            seed=int(d["seed"]),
        )
        if c.propagation not in PROPAGATION:
            known = ", ".join(PROPAGATION)
            raise ValueError(
                f"channels.propagation: unknown model {c.propagation!r}; expected one of {known}"
            )
        if c.data_rate_mbps not in RATES:
            raise ValueError(f"channels.data_rate_mbps: {c.data_rate_mbps} is not an 802.11p rate")
        return c

    def mode(self) -> str:
        r = self.data_rate_mbps
        name = f"{r:g}".replace(".", "_")
        return f"OfdmRate{name}MbpsBW10MHz"


# A copy's radios for a round: the members' positions (leader first), the interferers'.
Placement = tuple[list[tuple[float, float]], list[tuple[float, float]]]


@dataclass
class Round:
    """One copy's outcomes of a round: per member ``theta`` (1 received from the predecessor;
    1 for the leader), the received power [dBm] (NaN when lost, and for the leader), and the
    antenna distance to the predecessor [m] (NaN for the leader).

    Per member, over its links (:class:`Medium`'s ``links``, senders in bit order): ``heard``,
    a bit mask (bit ``b`` set when the beacon of its ``b``-th sender was decoded; 0 for the
    leader), and per link the received power (NaN when lost) and the antenna distance. With
    the default links (each follower hears its predecessor) ``heard`` is ``theta`` bit for
    bit, the leader's 0 aside."""

    theta: list[int]
    rssi: list[float]
    distance: list[float]
    heard: list[int]
    link_rssi: list[list[float]]
    link_distance: list[list[float]]


# Radios closer than this are moved apart (along x), as two antennas cannot share a place: two
# vehicles that SUMO reports as collided (a gap of minus a length) would otherwise stand at one
# point, where the path-loss models give an infinite power and ns-3's interference sum NaN.
MIN_SEPARATION_M = 1.0


def _apart(x: float, y: float, placed: list[tuple[float, float]]) -> tuple[float, float]:
    """``(x, y)`` moved along x until it is :data:`MIN_SEPARATION_M` from every radio placed
    before it in the round; appended to ``placed``."""
    while any(math.hypot(x - a, y - b) < MIN_SEPARATION_M for a, b in placed):
        x += MIN_SEPARATION_M
    placed.append((x, y))
    return x, y


def placement(scene: Any, state: Any) -> Placement:
    """Where this copy's radios are for a beacon round: every member's front (NaN when
    missing from SUMO), and the ``interferers`` other vehicles of this copy nearest to any
    member (each vehicle's front bumper, SUMO's position)."""
    sim, nan = scene.sim, (math.nan, math.nan)
    members = [
        nan if state.flags[i] & MISSING else tuple(sim.vehicle.getPosition(vid))
        for i, vid in enumerate(scene.ids)
    ]
    k = scene.config.channel.interferers if scene.config.channel else 0
    others: list[tuple[float, float]] = []
    if k:
        mine = set(scene.ids)
        here = [m for m in members if math.isfinite(m[0])]
        cand = []
        # The vehicles in SUMO: in a batch, listed once per step for every copy (Scene._present).
        for vid in scene._present():
            if vid in mine or not vid.startswith(scene.prefix):
                continue
            x, y = sim.vehicle.getPosition(vid)
            d = min((math.hypot(x - a, y - b) for a, b in here), default=math.inf)
            cand.append((d, vid, (x, y)))
        cand.sort()
        others = [c[2] for c in cand[:k]]
    return members, others


def attach(state: Any, r: Round) -> None:
    """Puts a round's outcomes into a :class:`~.wire.State` (making it version 3): per member
    its ``heard`` mask (the leader's 1), and its first link's received power and antenna
    distance. With the default links that is ``theta``, bit for bit; over a look-ahead
    topology, bit ``b`` is the member's ``b``-th link (the wire carries no power or distance
    of the others)."""
    from array import array

    state.received = bytearray([1] + r.heard[1:])
    state.rssi = array("d", [math.nan] + [x[0] if x else math.nan for x in r.link_rssi[1:]])
    state.distance = array("d", [math.nan] + [x[0] if x else math.nan for x in r.link_distance[1:]])


def _distance(members: list[tuple[float, float]], i: int, j: int) -> float:
    """The antenna distance of members ``i`` and ``j`` [m]; NaN when either is missing."""
    d = math.hypot(members[i][0] - members[j][0], members[i][1] - members[j][1])
    return d if math.isfinite(d) else math.nan


class Medium:
    """The ns-3 channels of one SUMO: copy ``j`` (run ``runs[j]``) has ``members`` platoon nodes
    and ``config.interferers`` more. ``links[i]`` lists the members whose beacons member ``i``
    uses, each ahead of it, in the bit order of :class:`Round`'s ``heard`` (a look-ahead
    topology's senders, as the Plexe relay numbers them); by default each follower uses its
    predecessor's. Every member beacons whatever the links: they only say what is reported."""

    def __init__(
        self,
        config: Ns3Config,
        runs: list[int],
        members: int,
        step_length: float,
        links: list[list[int]] | None = None,
    ) -> None:
        # links[i]: the members member i hears, ahead of it (the leader, 0, hears none).
        self.links = links if links is not None else [[]] + [[i - 1] for i in range(1, members)]
        if len(self.links) != members or any(
            any(not 0 <= j < i for j in senders) for i, senders in enumerate(self.links)
        ):
            raise ValueError(f"links: {self.links!r} are not senders ahead of each of {members} members")
        ns = load()
        self.ns, self.config, self.ts, self.members = ns, config, step_length, members
        cpp = ns.cppyy.gbl.platoon_ns3
        cpp.Reset(config.seed % (2**31 - 2) + 1)
        self.cpp = cpp
        count = members + config.interferers
        c = config
        self.copies = [
            cpp.Copy(
                count, c.propagation, c.tx_power_dbm, c.mode(), c.beacon_bytes, c.fading, r * STREAMS_PER_RUN
            )
            for r in runs
        ]
        self.round = 0

    def run_round(self, placements: list[Placement]) -> list[Round]:
        """Round ``self.round`` for every copy: ``placements[j]`` is copy ``j``'s (members'
        positions, leader first, NaN where missing; interferers' positions, at most
        ``config.interferers``) in network coordinates [m]. A missing member neither sends
        nor counts as received. Returns each copy's :class:`Round`."""
        k, ts, z, n = self.round, self.ts, self.config.antenna_height_m, self.members
        start = k * ts
        for copy, (members, others) in zip(self.copies, placements):
            copy.Forget(k)
            placed: list[tuple[float, float]] = []
            for i, (x, y) in enumerate(members):
                if math.isfinite(x) and math.isfinite(y):
                    x, y = _apart(x, y, placed)
                    copy.Place(i, x, y, z)
                    copy.Beacon(i, k, start, ts / 2)
                else:
                    copy.Place(i, 1e7 + 1e4 * i, 1e7, z)  # far away: hears nothing, heard by none
            for j in range(self.config.interferers):
                if j < len(others):
                    x, y = _apart(others[j][0], others[j][1], placed)
                    copy.Place(n + j, x, y, z)
                    copy.Beacon(n + j, k, start, ts / 2)
                else:
                    copy.Place(n + j, -1e7 - 1e4 * j, -1e7, z)
        self.cpp.RunUntil(start + ts)
        out = []
        for copy, (members, _) in zip(self.copies, placements):
            # (receiver, sender) -> received power, for this round's beacons between members.
            got: dict[tuple[int, int], float] = {}
            for h in copy.heard:
                if h.round == k and h.receiver < n and h.sender < n:
                    got[(h.receiver, h.sender)] = float(h.rssi)

            theta, rssi, distance = [1], [math.nan], [math.nan]
            for i in range(1, n):
                theta.append(1 if (i, i - 1) in got else 0)
                rssi.append(got.get((i, i - 1), math.nan))
                distance.append(_distance(members, i, i - 1))
            heard = [
                sum(1 << b for b, j in enumerate(senders) if (i, j) in got)
                for i, senders in enumerate(self.links)
            ]
            out.append(
                Round(
                    theta=theta,
                    rssi=rssi,
                    distance=distance,
                    heard=heard,
                    link_rssi=[
                        [got.get((i, j), math.nan) for j in senders] for i, senders in enumerate(self.links)
                    ],
                    link_distance=[
                        [_distance(members, i, j) for j in senders] for i, senders in enumerate(self.links)
                    ],
                )
            )
        self.round += 1
        return out

    def close(self) -> None:
        self.copies = []
        if self.ns is not None:
            self.cpp.Reset(1)


def main() -> int:
    """``python -m platoon_bridge.ns3channel``: imports ns-3 and reports, for the set-up scripts
    and for users checking their environment (exit 2 when it cannot be imported)."""
    try:
        load()
    except Ns3Unavailable as e:
        print(e, file=sys.stderr)
        return 2
    print("ns-3 imports")
    return 0


if __name__ == "__main__":
    sys.exit(main())
