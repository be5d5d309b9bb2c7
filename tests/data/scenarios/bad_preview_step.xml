<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_preview_step">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="ref" type="step_reference">
    <parameter name="preview_step" value="0"/>
  </component>
</scenario>
