<?xml version="1.0" encoding="UTF-8"?>
<!--
  generalisation/lemniscate.xml - what it shows: whether a GP model learned on the
  Lorenz flight carries over to another task in another place. G-PMPC (H = 1) flies a
  figure-8 of half-width 1 m at 0.4 m/s and 2 m height, centred at x = 3 m, where the
  Lorenz data never were (their x spans -0.77..0.87 m). The shipped translation model
  reads the position; ../models/translation_velocity.xml, trained on the same data,
  reads only velocities and controls (drag does not depend on where the vehicle is);
  fly it with the run option set tctrl.model=../models/translation_velocity.xml.
  Measured (seed 1), RMS x / y / z:
  shipped model 1.42 / 1.55 / 1.18 cm here and 1.30 / 1.52 / 1.02 cm centred at the
  origin (ref.cx=0, plant.x_start=0); the velocity model 1.34 / 1.51 / 0.86 cm in both
  places, identical to the digit.
-->
<scenario name="lemniscate_gpmpc">
  <description>G-PMPC (H = 1) on the Lorenz-trained GP models flying a 1 m figure-8 at 0.4 m/s, centred 3 m away from where the data were taken.</description>
  <experiment start="0" stop="40" step="0.01" seed="1"/>

  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="3"/>
    <parameter name="z_start" value="2"/>
  </component>
  <component name="ref" type="lemniscate_reference">
    <parameter name="preview" value="1"/>
    <parameter name="cx" value="3"/>
    <parameter name="radius" value="1"/>
    <parameter name="height" value="2"/>
    <parameter name="speed" value="0.4"/>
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
    <parameter name="model" value="../models/translation.xml"/>
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
  </component>
  <component name="actrl" type="gpmpc_rotation" period="0.01">
    <parameter name="model" value="../models/rotation.xml"/>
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

  <output file="lemniscate_gpmpc.csv">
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
