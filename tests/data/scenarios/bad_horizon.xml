<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_horizon">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="tctrl" type="nmpc_translation" period="0.01">
    <parameter name="horizon" value="0"/>
  </component>
</scenario>
