<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<nodes>
    <node id="n0" x="0.00" y="0.00" type="priority"/>
    <node id="n1" x="809.05" y="0.00" type="priority"/>
    <node id="n2" x="1066.16" y="93.58" type="priority"/>
    <node id="n3" x="1685.93" y="613.63" type="priority"/>
    <node id="n4" x="2328.71" y="847.58" type="priority"/>
    <node id="n5" x="3137.76" y="847.58" type="priority"/>
    <node id="n6" x="3780.55" y="1081.54" type="priority"/>
    <node id="n7" x="4400.31" y="1601.58" type="priority"/>
    <node id="n8" x="4657.43" y="1695.17" type="priority"/>
    <node id="n9" x="5466.47" y="1695.17" type="priority"/>
</nodes>
