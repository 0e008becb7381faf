<?xml version="1.0" encoding="UTF-8"?>
<!-- A road that narrows: two lanes for 1.2 km, then one. Lane 1 ends at node c: it has no
     connection to the one-lane edge e3. Build with
     python -m platoon_bridge.nets sumo_scenarios/checks/lane-end/lane-end -->
<nodes>
    <node id="a" x="0.0" y="0.0"/>
    <node id="b" x="600.0" y="0.0"/>
    <node id="c" x="1200.0" y="0.0"/>
    <node id="d" x="3000.0" y="0.0"/>
</nodes>
