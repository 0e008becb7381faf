"""The bridge's ns-3 channel against a real ns-3 (the pip wheel, through cppyy)."""

from __future__ import annotations

import math

import pytest

# ns-3 itself: tests/run.sh installs it (tools/setup-venv.sh --with-ns3); without it these fail.
from platoon_bridge.ns3channel import Medium, Ns3Config

# log-distance without fading: the received power is a function of the distance alone, 46.7 dB
# at 1 m and 30 dB a decade. At 40 dBm: -71 dBm at 142 m (30 dB above what 6 Mb/s needs),
# -111 dBm at 3,000 m (10 dB below the sensitivity, -101 dBm).
DETERMINISTIC = Ns3Config(propagation="log-distance", fading=False, tx_power_dbm=40.0, seed=3)


def _line(gaps: list[float], x0: float = 5000.0) -> list[tuple[float, float]]:
    xs = [x0]
    for g in gaps:
        xs.append(xs[-1] - g)
    return [(x, 0.0) for x in xs]


def test_received_power_follows_the_distance():
    m = Medium(DETERMINISTIC, [0], 4, 1.0)
    try:
        for _ in range(5):
            (r,) = m.run_round([(_line([142.0, 3000.0, 142.0]), [])])
            assert r.theta == [1, 1, 0, 1]
            assert math.isnan(r.rssi[0]) and math.isnan(r.rssi[2])
            # Path loss 46.7 + 30 log10(d) dB, the model's defaults.
            want = 40.0 - (46.6777 + 30.0 * math.log10(142.0))
            assert abs(r.rssi[1] - want) < 0.01 and abs(r.rssi[3] - want) < 0.01
            assert r.distance[1:] == pytest.approx([142.0, 3000.0, 142.0])
            # The default links are the predecessors': their masks are theta.
            assert r.heard == [0, 1, 0, 1]
            assert r.link_distance[1:] == [[d] for d in r.distance[1:]]
    finally:
        m.close()


def test_each_link_of_a_look_ahead_topology_is_reported():
    """Member 1 hears the leader 3,000 m ahead (lost); members 2 and 3 hear their predecessors
    142 m ahead (received) and, through their second links, the leader 3,142 m ahead (lost)
    and member 1 284 m ahead (received): bit b of a mask is the b-th sender's beacon."""
    links = [[], [0], [1, 0], [2, 1]]
    m = Medium(DETERMINISTIC, [0], 4, 1.0, links=links)
    try:
        for _ in range(3):
            (r,) = m.run_round([(_line([3000.0, 142.0, 142.0]), [])])
            assert r.heard == [0, 0, 0b01, 0b11]
            assert r.theta == [1, 0, 1, 1]
            assert r.link_distance[2] == pytest.approx([142.0, 3142.0])
            assert r.link_distance[3] == pytest.approx([142.0, 284.0])
            assert math.isnan(r.link_rssi[1][0]) and math.isnan(r.link_rssi[2][1])
            for d, got in [(142.0, r.link_rssi[3][0]), (284.0, r.link_rssi[3][1])]:
                want = 40.0 - (46.6777 + 30.0 * math.log10(d))
                assert abs(got - want) < 0.01, (d, got, want)
    finally:
        m.close()


def test_links_from_behind_are_refused():
    with pytest.raises(ValueError, match="links"):
        Medium(DETERMINISTIC, [0], 3, 1.0, links=[[], [0], [1, 2]])


def test_missing_member_neither_sends_nor_receives():
    m = Medium(DETERMINISTIC, [0], 3, 1.0)
    try:
        members = _line([142.0, 142.0])
        members[1] = (math.nan, math.nan)
        (r,) = m.run_round([(members, [])])
        assert r.theta == [1, 0, 0]
    finally:
        m.close()


def test_a_runs_losses_depend_on_its_run_alone():
    """Run 7's losses are the same alone and as the second copy of a batch, and after another
    medium ran in the process: every copy's streams come from its run number."""
    lossy = Ns3Config(propagation="3gpp-v2v-highway", tx_power_dbm=20.0, seed=5)
    line = _line([142.0] * 5)

    def losses(runs: list[int], copy: int) -> list[list[int]]:
        m = Medium(lossy, runs, 6, 1.0)
        try:
            return [m.run_round([(line, [])] * len(runs))[copy].theta for _ in range(60)]
        finally:
            m.close()

    alone = losses([7], 0)
    assert 0 < sum(map(sum, alone)) < 60 * 6, "some beacons lost, some received"
    assert losses([3, 7], 1) == alone
    assert losses([7], 0) == alone
    assert losses([8], 0) != alone


def test_radios_at_one_place_are_moved_apart():
    """Two vehicles that SUMO reports collided stand at one point: ns-3's path loss there is
    infinite (and its interference sum NaN, an abort). The radios are set 1 m apart instead."""
    lossy = Ns3Config(propagation="3gpp-v2v-urban", tx_power_dbm=10.0, seed=2)
    m = Medium(lossy, [0], 3, 1.0)
    try:
        members = [(100.0, 5.0), (40.0, 5.0), (40.0, 5.0)]
        for _ in range(3):
            (r,) = m.run_round([(members, [])])
            # 1 m in TR 37.885's urban LOS model: 38.77 + 18.2 log10(5.9) = 52.8 dB of path
            # loss, so -42.8 dBm on average; -70 dBm is 27 dB below, nine shadowing sigmas.
            assert r.theta[2] == 1 and r.rssi[2] > -70.0, "1 m apart: received, and strongly"
    finally:
        m.close()
