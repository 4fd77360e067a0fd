<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<connections>
    <connection from="e1" to="e2" fromLane="0" toLane="0"/>
    <connection from="e1" to="e2" fromLane="1" toLane="1"/>
    <connection from="e1" to="e2" fromLane="2" toLane="2"/>
</connections>
