<?xml version="1.0" encoding="UTF-8"?>
<!--
  step.xml - what it shows: the baseline controller's response to a 1 m position step
  in x and y and a 0.5 m climb at t = 1 s, starting from hover at (0, 0, 1) m. The
  translation loop's tilt limit (0.5 rad) bounds the manoeuvre; the recorded
  saturation flag shows whether the rotors ever hit their limits.
-->
<scenario name="step">
  <description>Baseline controller: step from (0, 0, 1) m to (1, 1, 1.5) m at t = 1 s.</description>
  <experiment start="0" stop="8" step="0.01"/>

  <component name="plant" type="quadrotor">
    <parameter name="z_start" value="1"/>
  </component>
  <component name="ref" type="step_reference">
    <parameter name="z_initial" value="1"/>
    <parameter name="x_final" value="1"/>
    <parameter name="y_final" value="1"/>
    <parameter name="z_final" value="1.5"/>
    <parameter name="step_time" value="1"/>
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

  <output file="step.csv">
    <record component="plant"/>
    <record component="ref"/>
    <record component="tctrl"/>
    <record component="actrl"/>
  </output>
  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
  <metric name="psi" output="plant.psi" reference="ref.psi_ref"/>
</scenario>
