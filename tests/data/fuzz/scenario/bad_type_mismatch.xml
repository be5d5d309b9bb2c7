<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_type_mismatch">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="plant" type="quadrotor"/>
  <component name="other" type="quadrotor"/>
  <connection from="plant.saturated" to="other.U1"/>
</scenario>
