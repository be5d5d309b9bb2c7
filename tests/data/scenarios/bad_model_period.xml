<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_model_period">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="actrl" type="gpmpc_rotation" period="0.02">
    <parameter name="model" value="../../../scenarios/models/rotation.xml"/>
    <parameter name="sample_period" value="0.02"/>
  </component>
</scenario>
