<?xml version="1.0" encoding="UTF-8"?>
<!-- Hover under seeded noise for 2 s: the base of the study tests. -->
<scenario name="good_study">
  <description>Hover for 2 s under seeded noise: the study tests.</description>
  <experiment start="0" stop="2" step="0.01" seed="3"/>

  <component name="plant" type="quadrotor">
    <parameter name="z_start" value="1"/>
  </component>
  <component name="ref" type="step_reference">
    <parameter name="z_initial" value="1"/>
    <parameter name="z_final" value="1"/>
  </component>
  <component name="noise" type="gaussian_noise">
    <parameter name="sigma1" value="0.5"/>
    <parameter name="sigma2" value="0.5"/>
    <parameter name="sigma3" value="0.5"/>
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

  <connection from="noise.w1" to="plant.eps_x"/>
  <connection from="noise.w2" to="plant.eps_y"/>
  <connection from="noise.w3" to="plant.eps_z"/>
  <output file="good_study.csv">
    <record component="plant"/>
    <record component="tctrl"/>
    <record component="actrl"/>
  </output>
  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
  <metric name="psi" output="plant.psi" reference="ref.psi_ref"/>
</scenario>
