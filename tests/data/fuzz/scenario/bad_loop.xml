<?xml version="1.0" encoding="UTF-8"?>
<scenario name="bad_loop">
  <experiment start="0" stop="1" step="0.01"/>
  <component name="tctrl" type="baseline_translation"/>
  <component name="actrl" type="baseline_attitude"/>
  <connection from="tctrl.phi_d" to="actrl.phi_d"/>
  <connection from="actrl.U2" to="tctrl.psi_d"/>
</scenario>
