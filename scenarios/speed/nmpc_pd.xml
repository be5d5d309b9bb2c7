<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/nmpc_pd.xml - what it shows: the NMPC of nmpc.xml (eq. 5, no drag) over the PD
  attitude loop that gpmpc_cascade.xml flies (kp_att = 900, kd_att = 54), the
  like-for-like comparison for it. Its model takes the commanded tilt as reached at
  once. Measured (seed 1), position RMS x / y / z: 7.2 / 7.4 / 0.4 cm at 2 m/s, 13.5 /
  12.6 / 3.8 cm at 5 m/s, 15.7 / 15.1 / 11.5 cm at 8 m/s. Longer horizons lose the
  vehicle at 8 m/s (H = 5, 10, 15, measured): over 50 ms and more the instant-tilt
  model's plan is far from what the lagging attitude flies.
-->
<scenario name="speed_nmpc_pd">
  <description>NMPC (H = 1) assuming no drag over the PD attitude loop of gpmpc_cascade.xml, 5 m circle at 8 m/s (ref.speed sets 2 or 5).</description>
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
  <component name="actrl" type="baseline_attitude" period="0.01">
    <!-- the attitude loop of the cascade model's data (collect_cascade.xml) -->
    <parameter name="kp_att" value="900"/>
    <parameter name="kd_att" value="54"/>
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

  <output file="speed_nmpc_pd.csv">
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
