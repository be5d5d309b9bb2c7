<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_curve">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="ref" type="circle_reference">
    <parameter name="radius" value="0"/>
    <parameter name="speed" value="-1"/>
  </component>
</scenario>
