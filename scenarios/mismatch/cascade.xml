<?xml version="1.0" encoding="UTF-8"?>
<!--
  mismatch/cascade.xml - what it shows: the baseline cascade (nominal parameters) on
  the mismatched vehicle under the unit-variance noise of gpmpc.xml and nmpc.xml.
-->
<scenario name="mismatch_cascade">
  <description>Baseline cascade (nominal parameters) on the mismatched vehicle, unit-variance noise.</description>
  <experiment start="0" stop="100" step="0.01" seed="1"/>

  <!-- The mismatched vehicle: mass +30 %, drag x3, inertia +20 % of the nominal OS4. -->
  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="-0.24513437709485483"/>
    <parameter name="y_start" value="-0.18719364353772783"/>
    <parameter name="z_start" value="1.9845429090893376"/>
    <parameter name="m" value="0.845"/>
    <parameter name="Kt_x" value="0.3"/>
    <parameter name="Kt_y" value="0.3"/>
    <parameter name="Kt_z" value="0.3"/>
    <parameter name="Kr_phi" value="0.3"/>
    <parameter name="Kr_theta" value="0.3"/>
    <parameter name="Kr_psi" value="0.3"/>
    <parameter name="Ixx" value="0.009"/>
    <parameter name="Iyy" value="0.009"/>
    <parameter name="Izz" value="0.0156"/>
  </component>
  <component name="ref" type="lorenz_reference"/>
  <component name="noise" type="gaussian_noise">
    <!-- translational disturbance [m/s^2] -->
    <parameter name="sigma1" value="1"/>
    <parameter name="sigma2" value="1"/>
    <parameter name="sigma3" value="1"/>
    <!-- rotational disturbance [rad/s^2] -->
    <parameter name="sigma4" value="1"/>
    <parameter name="sigma5" value="1"/>
    <parameter name="sigma6" value="1"/>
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
  <connection from="noise.w4" to="plant.eps_phi"/>
  <connection from="noise.w5" to="plant.eps_theta"/>
  <connection from="noise.w6" to="plant.eps_psi"/>

  <output file="mismatch_cascade.csv">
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
