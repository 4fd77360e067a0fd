<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<nodes>
    <node id="n0" x="0.00" y="0.00" type="priority"/>
    <node id="n1" x="1000.00" y="0.00" type="priority"/>
    <node id="n2" x="2000.00" y="0.00" type="priority"/>
    <node id="n3" x="3000.00" y="0.00" type="priority"/>
    <node id="n4" x="4000.00" y="0.00" type="priority"/>
    <node id="n5" x="5000.00" y="0.00" type="priority"/>
    <node id="n6" x="6000.00" y="0.00" type="priority"/>
</nodes>
