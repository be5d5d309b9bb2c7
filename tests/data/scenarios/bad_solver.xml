<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_solver">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="actrl" type="nmpc_rotation" period="0.01">
    <parameter name="solver" value="newton"/>
  </component>
</scenario>
