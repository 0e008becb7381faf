"""Lane-level route validation, the same rule as the Rust scenario crate (``rust/scenario/src/
lanes.rs``), for every network the bridge loads (those inside the SUMO package included).

Without lane changes a vehicle stays on the lanes the connections give: from lane ``l`` of edge
``a`` it enters edge ``b`` on a lane that one of ``l``'s connections to ``b`` leads to. Where
there are several, SUMO takes the one whose continuation along the route is the longest, so the
route is drivable from ``depart_lane`` exactly when some chain of connections reaches the last
edge. Otherwise SUMO would stop the vehicle at the end of a lane ("no connection to the next
edge"): :func:`lane_plan` says so before the run, with the edge pair, the lane and the fix.
"""

from __future__ import annotations

from collections.abc import Callable


def lane_plan(
    route: list[str],
    depart_lane: int,
    lanes: Callable[[str], list[int]],
    links: Callable[[str, int, str], list[int]],
    count: Callable[[str], int],
) -> tuple[str, str] | None:
    """``None`` when the route is drivable from ``depart_lane`` without lane changes, else the
    field at fault and the message. ``lanes(e)``: the lanes of ``e`` cars may use;
    ``links(a, l, b)``: the lanes of ``b`` that lane ``l`` of ``a`` connects to; ``count(e)``:
    the number of lanes of ``e``."""
    first, last = route[0], len(route) - 1
    n = count(first)
    if depart_lane >= n:
        last_lane = max(n - 1, 0)
        has = f'edge "{first}" of the route has {n} lane(s) (0 to {last_lane})'
        return ("sumo.depart_lane", f"{has}; got {depart_lane}")
    if depart_lane not in lanes(first):
        return ("sumo.depart_lane", f'lane {depart_lane} of edge "{first}" does not admit passenger cars')
    depth: list[dict[int, int]] = [{} for _ in route]
    depth[last] = {lane: 0 for lane in lanes(route[last])}
    for j in range(last - 1, -1, -1):
        for lane in lanes(route[j]):
            reach = [depth[j + 1][t] + 1 for t in links(route[j], lane, route[j + 1]) if t in depth[j + 1]]
            depth[j][lane] = max(reach, default=0)
    if depth[0].get(depart_lane) == last:
        return None
    j, lane = 0, depart_lane
    driven = [f"{route[0]}_{lane}"]
    while j < last:
        nxt = [(depth[j + 1][t], -t) for t in links(route[j], lane, route[j + 1]) if t in depth[j + 1]]
        if not nxt:
            break
        j, lane = j + 1, -max(nxt)[1]
        driven.append(f"{route[j]}_{lane}")
    good = [str(x) for x in lanes(first) if depth[0].get(x) == last]
    if not good:
        fix = (
            f'no lane of edge "{first}" reaches the end of the route without lane changes: '
            'set sumo.lane_changes = "strategic", or shorten the route'
        )
    elif len(good) == 1:
        fix = f'choose depart_lane = {good[0]}, or set sumo.lane_changes = "strategic"'
    else:
        fix = f'choose depart_lane = one of {", ".join(good)}, or set sumo.lane_changes = "strategic"'
    ends, to = f'lane "{route[j]}_{lane}" of edge "{route[j]}"', f'edge "{route[j + 1]}"'
    message = (
        f'with lane_changes = "off" the platoon cannot drive this route: {ends} has no connection to {to} '
        f"(the lanes from depart_lane = {depart_lane}: {' -> '.join(driven)}); {fix}"
    )
    return ("sumo.route", message)
