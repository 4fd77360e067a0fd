<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<connections>
    <connection from="ramp" to="merge" fromLane="0" toLane="0"/>
    <connection from="e1" to="merge" fromLane="0" toLane="1"/>
    <connection from="e1" to="merge" fromLane="1" toLane="2"/>
    <connection from="e1" to="merge" fromLane="2" toLane="3"/>
    <connection from="merge" to="e2" fromLane="1" toLane="0"/>
    <connection from="merge" to="e2" fromLane="2" toLane="1"/>
    <connection from="merge" to="e2" fromLane="3" toLane="2"/>
</connections>
