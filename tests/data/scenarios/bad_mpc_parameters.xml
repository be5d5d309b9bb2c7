<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_mpc_parameters">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="tctrl" type="gpmpc_translation" period="0.01">
    <parameter name="model" value="../../../scenarios/models/translation.xml"/>
    <parameter name="Q_x" value="-1"/>
    <parameter name="propagation" value="cubic"/>
  </component>
</scenario>
