<?xml version="1.0" encoding="UTF-8"?>
<!--
  mismatch/gpmpc.xml - what it shows: the case that motivates the paper. G-PMPC
  (H = 1) on GP models learned on the mismatched vehicle (models/, from collect.xml)
  flies the Lorenz task; the GPs learn what the nominal model gets wrong. Compare with
  nmpc.xml (the nominal model's MPC) and cascade.xml (the baseline). The GP
  controller's thrust trim is the data's hover thrust (m g of the real vehicle: a
  data-driven controller measures it); everything else is as lorenz_gpmpc.xml.
  Measured over 20 seeds (gpmpc run with 20 runs), position RMS x / y / z, mean over
  the seeds: this flight 2.26 / 1.87 / 2.77 cm, against nmpc.xml's 1.13 / 1.29 / 28.1 cm
  (the nominal model's thrust deficit: a steady sag) and cascade.xml's
  2.14 / 2.24 / 32.6 cm; the 3-axis position RMSE 4.0 cm against 28.2 and 32.7 cm.
  See README "Reproducing the paper".
-->
<scenario name="mismatch_gpmpc">
  <description>G-PMPC on GP models of the mismatched vehicle, Lorenz task, unit-variance noise.</description>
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
  <component name="ref" type="lorenz_reference">
    <parameter name="preview" value="1"/>
  </component>
  <component name="noise" type="gaussian_noise">
    <parameter name="sigma1" value="1"/>
    <parameter name="sigma2" value="1"/>
    <parameter name="sigma3" value="1"/>
    <parameter name="sigma4" value="1"/>
    <parameter name="sigma5" value="1"/>
    <parameter name="sigma6" value="1"/>
  </component>
  <component name="tctrl" type="gpmpc_translation" period="0.01">
    <parameter name="horizon" value="1"/>
    <parameter name="U1_trim" value="8.28945"/>
    <parameter name="solver" value="lbfgs"/>
  </component>
  <component name="actrl" type="gpmpc_rotation" period="0.01">
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
  </component>

  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot"/>
  <bus from="ref" to="tctrl" variables="x_ref_* y_ref_* z_ref_* x_dot_ref_* y_dot_ref_* z_dot_ref_*"/>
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

  <output file="mismatch_gpmpc.csv">
    <record component="plant"/>
    <record variable="ref.x_ref"/>
    <record variable="ref.y_ref"/>
    <record variable="ref.z_ref"/>
    <record variable="ref.psi_ref"/>
    <record component="tctrl"/>
    <record component="actrl"/>
  </output>
  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
  <metric name="phi" output="plant.phi" reference="tctrl.phi_d"/>
  <metric name="theta" output="plant.theta" reference="tctrl.theta_d"/>
  <metric name="psi" output="plant.psi" reference="ref.psi_ref"/>
</scenario>
