<?xml version="1.0" encoding="UTF-8"?>
<!--
  hover.xml - what it shows: the baseline hierarchical controller holding the
  quadrotor at a set point 1 m above the origin, with no disturbance. The plant starts
  exactly there, so every tracking error stays at round-off level; a run that drifts
  points at the plant, the controller or the coupling.
-->
<scenario name="hover">
  <description>Baseline controller holding hover at (0, 0, 1) m for 10 s, no disturbance.</description>
  <experiment start="0" stop="10" step="0.01"/>

  <component name="plant" type="quadrotor">
    <parameter name="z_start" value="1"/>
  </component>
  <component name="ref" type="step_reference">
    <parameter name="z_initial" value="1"/>
    <parameter name="z_final" value="1"/>
  </component>
  <component name="tctrl" type="baseline_translation" period="0.01"/>
  <component name="actrl" type="baseline_attitude" period="0.01"/>

  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot"/>
  <bus from="ref" to="tctrl" variables="x_ref x_dot_ref x_ddot_ref y_ref y_dot_ref y_ddot_ref z_ref z_dot_ref z_ddot_ref"/>
  <connection from="ref.psi_ref" to="tctrl.psi_d"/>
  <bus from="plant" to="actrl" variables="phi phi_dot theta theta_dot psi psi_dot"/>
  <bus from="tctrl" to="actrl" variables="phi_d theta_d"/>
  <connection from="ref.psi_ref" to="actrl.psi_d"/>
  <bus from="tctrl" to="plant" variables="U1"/>
  <bus from="actrl" to="plant" variables="U2 U3 U4"/>

  <output file="hover.csv">
    <record component="plant"/>
    <record component="tctrl"/>
    <record component="actrl"/>
  </output>
  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
  <metric name="psi" output="plant.psi" reference="ref.psi_ref"/>
</scenario>
