<?xml version="1.0" encoding="UTF-8"?>
<!-- A minimal valid scenario: the plant falls freely for 1 s; the test base. -->
<scenario name="good_minimal">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="plant" type="quadrotor">
    <parameter name="z_start" value="10"/>
  </component>
  <component name="src" type="signal"/>
  <connection from="src.y" to="plant.U1"/>
  <output file="good_minimal.csv">
    <record variable="plant.z"/>
  </output>
</scenario>
