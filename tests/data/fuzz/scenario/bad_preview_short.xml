<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_preview_short">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="ref" type="lorenz_reference"><parameter name="preview" value="1"/></component>
  <component name="tctrl" type="nmpc_translation" period="0.01"><parameter name="horizon" value="3"/></component>
  <bus from="ref" to="tctrl" variables="x_ref_* x_dot_ref_*"/>
</scenario>
