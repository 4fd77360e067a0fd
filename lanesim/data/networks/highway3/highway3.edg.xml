<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<edges>
    <edge id="e0" from="n0" to="n1" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="0.00,0.00 1000.00,0.00"/>
    <edge id="e1" from="n1" to="n2" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="1000.00,0.00 2000.00,0.00"/>
    <edge id="e2" from="n2" to="n3" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="2000.00,0.00 3000.00,0.00"/>
    <edge id="e3" from="n3" to="n4" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="3000.00,0.00 4000.00,0.00"/>
    <edge id="e4" from="n4" to="n5" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="4000.00,0.00 5000.00,0.00"/>
    <edge id="e5" from="n5" to="n6" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="5000.00,0.00 6000.00,0.00"/>
</edges>
