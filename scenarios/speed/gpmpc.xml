<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/gpmpc.xml - what it shows: the speed study's GP-MPC, NOT YET WORKING. G-PMPC
  (H = 1) flies a 5 m circle at 2 m height, ramping up to ref.speed (8 m/s; set 2 or 5)
  over 4 s, on GP models trained on speed/collect.xml (the translation model on
  velocities and controls only, models/translation_velocity.xml). The plant has its
  drag; compare with nmpc.xml, whose model assumes none.
  Measured (seed 1): the vehicle is LOST at 2, 5 and 8 m/s. At 2 m/s it sinks from the
  start while U1 stays at the hover value: near hover the 170-point GP, spread over
  speeds up to 9 m/s and thrusts up to 14 N, mispredicts the vertical acceleration,
  and once the sink rate leaves the data (|z_dot| <= 0.3 m/s there) its U1 gradient
  vanishes. The same happens with the position-dependent model, with 400 points, and
  with nmpc_rotation in place of the GP rotation controller. What would fix it:
  collection flights that hold each speed and excite the vertical axis.
-->
<scenario name="speed_gpmpc">
  <description>G-PMPC (H = 1) on GP models learned on the circle data, 5 m circle at 8 m/s (ref.speed sets 2 or 5).</description>
  <experiment start="0" stop="20" step="0.01" seed="1"/>

  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="5"/>
    <parameter name="z_start" value="2"/>
  </component>
  <component name="ref" type="circle_reference">
    <parameter name="preview" value="1"/>
    <parameter name="radius" value="5"/>
    <parameter name="height" value="2"/>
    <parameter name="speed" value="8"/>
    <parameter name="ramp_time" value="4"/>
  </component>
  <component name="noise" type="gaussian_noise">
    <!-- the collection flights' disturbance: 0.5 m/s^2 and 2 rad/s^2 -->
    <parameter name="sigma1" value="0.5"/>
    <parameter name="sigma2" value="0.5"/>
    <parameter name="sigma3" value="0.5"/>
    <parameter name="sigma4" value="2"/>
    <parameter name="sigma5" value="2"/>
    <parameter name="sigma6" value="2"/>
  </component>
  <component name="tctrl" type="gpmpc_translation" period="0.01">
    <parameter name="model" value="models/translation_velocity.xml"/>
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
    <parameter name="max_tilt" value="1.1"/>
    <!-- Softer position weights than the Lorenz task's 2500: with those the NMPC loses
         the vehicle at 5 m/s (measured), with 500 it flies 2 and 5 m/s. -->
    <parameter name="Q_x" value="500"/>
    <parameter name="Q_y" value="500"/>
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

  <output file="speed_gpmpc.csv">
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
