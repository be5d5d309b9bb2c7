<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_model_missing">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="tctrl" type="gpmpc_translation" period="0.01">
    <parameter name="model" value="no_such_model.xml"/>
  </component>
</scenario>
