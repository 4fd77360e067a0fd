<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<nodes>
    <node id="n0" x="0.00" y="5.25" type="priority"/>
    <node id="n1" x="750.00" y="5.25" type="priority"/>
    <node id="n2" x="1500.00" y="5.25" type="priority"/>
    <node id="n3" x="1750.00" y="3.50" type="priority"/>
    <node id="n4" x="2500.00" y="5.25" type="priority"/>
    <node id="n5" x="3250.00" y="5.25" type="priority"/>
    <node id="n6" x="4000.00" y="5.25" type="priority"/>
    <node id="ramp_start" x="1138.93" y="-36.40" type="priority"/>
</nodes>
