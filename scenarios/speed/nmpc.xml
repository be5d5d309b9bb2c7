<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/nmpc.xml - what it shows: the speed study's nominal MPC. H = 1, a 5 m circle at
  2 m height, ramping up to ref.speed (8 m/s; set 2 or 5) over 4 s; the plant has its
  drag (0.1 N s/m, 0.1 N m s) and the MPC's model assumes none (Kt = Kr = 0).
  Measured (seed 1), position RMS x / y / z: 7.2 / 7.4 / 0.5 cm at 2 m/s,
  13.6 / 12.7 / 4.1 cm at 5 m/s, 16.1 / 15.4 / 10.6 cm at 8 m/s. The attitude
  controller's torque weights are 0.01: with 1 it lagged the attitude 8 m/s asks for
  and lost the vehicle.
-->
<scenario name="speed_nmpc">
  <description>Nominal MPC (H = 1) assuming no drag, 5 m circle at 8 m/s (ref.speed sets 2 or 5).</description>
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
  <!-- The nominal model without drag (Kt = Kr = 0): what the GP has to learn. -->
  <component name="tctrl" type="nmpc_translation" period="0.01">
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
    <parameter name="max_tilt" value="1.1"/>
    <!-- Softer position weights than the Lorenz task's 2500: with those the NMPC loses
         the vehicle at 5 m/s (measured), with 500 it flies 2 and 5 m/s. -->
    <parameter name="Q_x" value="500"/>
    <parameter name="Q_y" value="500"/>
    <parameter name="Kt_x" value="0"/>
    <parameter name="Kt_y" value="0"/>
    <parameter name="Kt_z" value="0"/>
  </component>
  <component name="actrl" type="nmpc_rotation" period="0.01">
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
    <!-- cheap torques: the attitude must follow a tilt of 0.92 rad turning at 1.6 rad/s -->
    <parameter name="R_U2" value="0.01"/>
    <parameter name="R_U3" value="0.01"/>
    <parameter name="Kr_phi" value="0"/>
    <parameter name="Kr_theta" value="0"/>
    <parameter name="Kr_psi" value="0"/>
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

  <output file="speed_nmpc.csv">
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
