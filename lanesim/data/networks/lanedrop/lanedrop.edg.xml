<?xml version="1.0" encoding="UTF-8"?>
<!-- lanesim plain XML -->
<edges>
    <edge id="e0" from="n0" to="n1" priority="2" numLanes="4" speed="36.10" width="3.50" spreadType="center"
          shape="0.00,7.00 1000.00,7.00"/>
    <edge id="e1" from="n1" to="n2" priority="2" numLanes="4" speed="36.10" width="3.50" spreadType="center"
          shape="1000.00,7.00 2000.00,7.00"/>
    <edge id="e2" from="n2" to="n3" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="2000.00,5.25 3000.00,5.25"/>
    <edge id="e3" from="n3" to="n4" priority="2" numLanes="3" speed="36.10" width="3.50" spreadType="center"
          shape="3000.00,5.25 4000.00,5.25"/>
</edges>
