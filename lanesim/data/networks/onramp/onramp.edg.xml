<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<edges>
    <edge id="e0" from="n0" to="n1" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="0.00,5.25 750.00,5.25"/>
    <edge id="e1" from="n1" to="n2" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="750.00,5.25 1500.00,5.25"/>
    <edge id="merge" from="n2" to="n3" priority="2" numLanes="4" speed="36.10" width="3.50" spreadType="center"
          shape="1500.00,3.50 1750.00,3.50"/>
    <edge id="e2" from="n3" to="n4" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="1750.00,5.25 2500.00,5.25"/>
    <edge id="e3" from="n4" to="n5" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="2500.00,5.25 3250.00,5.25"/>
    <edge id="e4" from="n5" to="n6" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="3250.00,5.25 4000.00,5.25"/>
    <edge id="ramp" from="ramp_start" to="n2" priority="1" numLanes="1" speed="25.00" width="3.50" spreadType="center"
          shape="1138.93,-36.40 1437.28,-5.04 1446.22,-4.17 1455.16,-3.43 1464.12,-2.82 1473.08,-2.35 1482.05,-2.02 1491.02,-1.82 1500.00,-1.75"/>
</edges>
