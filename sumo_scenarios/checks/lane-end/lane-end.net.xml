<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-15T07:51:51.671780+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="sumo_scenarios/checks/lane-end/lane-end.nod.xml"/>
        <edge-files value="sumo_scenarios/checks/lane-end/lane-end.edg.xml"/>
        <connection-files value="sumo_scenarios/checks/lane-end/lane-end.con.xml"/>
    </input>

    <output>
        <output-file value="sumo_scenarios/checks/lane-end/lane-end.net.xml.partial"/>
    </output>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,3000.00,0.00" origBoundary="0.00,0.00,3000.00,0.00" projParameter="!"/>

    <edge id=":b_0" function="internal">
        <lane id=":b_0_0" index="0" speed="36.00" length="0.10" shape="600.00,-4.80 600.00,-4.80"/>
        <lane id=":b_0_1" index="1" speed="36.00" length="0.10" shape="600.00,-1.60 600.00,-1.60"/>
    </edge>
    <edge id=":c_0" function="internal">
        <lane id=":c_0_0" index="0" speed="36.00" length="8.81" shape="1196.00,-4.80 1198.46,-4.30 1200.00,-3.20 1201.54,-2.10 1204.00,-1.60"/>
    </edge>

    <edge id="e1" from="a" to="b" priority="-1">
        <lane id="e1_0" index="0" speed="36.00" length="600.00" shape="0.00,-4.80 600.00,-4.80"/>
        <lane id="e1_1" index="1" speed="36.00" length="600.00" shape="0.00,-1.60 600.00,-1.60"/>
    </edge>
    <edge id="e2" from="b" to="c" priority="-1">
        <lane id="e2_0" index="0" speed="36.00" length="596.00" shape="600.00,-4.80 1196.00,-4.80"/>
        <lane id="e2_1" index="1" speed="36.00" length="596.00" shape="600.00,-1.60 1196.00,-1.60"/>
    </edge>
    <edge id="e3" from="c" to="d" priority="-1">
        <lane id="e3_0" index="0" speed="36.00" length="1796.00" shape="1204.00,-1.60 3000.00,-1.60"/>
    </edge>

    <junction id="a" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-6.40"/>
    <junction id="b" type="priority" x="600.00" y="0.00" incLanes="e1_0 e1_1" intLanes=":b_0_0 :b_0_1" shape="600.00,0.00 600.00,-6.40 600.00,0.00">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="c" type="priority" x="1200.00" y="0.00" incLanes="e2_0 e2_1" intLanes=":c_0_0" shape="1204.00,0.00 1204.00,-3.20 1200.97,-4.03 1199.03,-5.57 1197.79,-6.16 1196.00,-6.40 1196.00,0.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="d" type="dead_end" x="3000.00" y="0.00" incLanes="e3_0" intLanes="" shape="3000.00,-3.20 3000.00,0.00"/>

    <connection from="e1" to="e2" fromLane="0" toLane="0" via=":b_0_0" dir="s" state="M"/>
    <connection from="e1" to="e2" fromLane="1" toLane="1" via=":b_0_1" dir="s" state="M"/>
    <connection from="e2" to="e3" fromLane="0" toLane="0" via=":c_0_0" dir="s" state="M"/>

    <connection from=":b_0" to="e2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":b_0" to="e2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":c_0" to="e3" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
