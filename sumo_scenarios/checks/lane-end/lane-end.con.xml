<?xml version="1.0" encoding="UTF-8"?>
<!-- Lane by lane: e1 to e2 straight on; only lane 0 of e2 continues onto e3. -->
<connections>
    <connection from="e1" to="e2" fromLane="0" toLane="0"/>
    <connection from="e1" to="e2" fromLane="1" toLane="1"/>
    <connection from="e2" to="e3" fromLane="0" toLane="0"/>
</connections>
