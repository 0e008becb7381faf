<?xml version="1.0" encoding="UTF-8"?>
<edges>
    <edge id="e1" from="a" to="b" numLanes="2" speed="36.0"/>
    <edge id="e2" from="b" to="c" numLanes="2" speed="36.0"/>
    <edge id="e3" from="c" to="d" numLanes="1" speed="36.0"/>
</edges>
