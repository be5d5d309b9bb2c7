<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/collect.xml - what it shows: the training data of the speed study. The baseline
  cascade flies a circle of radius 5 m at 2 m height, accelerating uniformly from rest
  to 9 m/s over 90 s (then 10 s at 9 m/s), so the data cover every speed the study
  flies (2, 5 and 8 m/s), with the excitation of collect_lorenz.xml. The plant has its
  nominal drag (Kt = 0.1 N s/m, Kr = 0.1 N m s). `gpmpc collect
  scenarios/speed/collect.xml -o DIR`; models/README.md trains on the result.
-->
<scenario name="speed_collect">
  <description>Baseline cascade on a 5 m circle, accelerating from rest to 9 m/s over 90 s, with excitation, sampling GP training data.</description>
  <experiment start="0" stop="100" step="0.01" seed="1"/>

  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="5"/>
    <parameter name="z_start" value="2"/>
  </component>
  <component name="ref" type="circle_reference">
    <parameter name="radius" value="5"/>
    <parameter name="height" value="2"/>
    <parameter name="speed" value="9"/>
    <parameter name="ramp_time" value="90"/>
  </component>
  <component name="noise" type="gaussian_noise">
    <!-- translational disturbance [m/s^2] -->
    <parameter name="sigma1" value="0.5"/>
    <parameter name="sigma2" value="0.5"/>
    <parameter name="sigma3" value="0.5"/>
    <!-- rotational disturbance [rad/s^2] -->
    <parameter name="sigma4" value="2"/>
    <parameter name="sigma5" value="2"/>
    <parameter name="sigma6" value="2"/>
  </component>
  <!-- Excitation for identification: white angular accelerations added to the
       attitude controller's commands, 30 rad/s^2 in roll and pitch and 3 in yaw
       (standard deviations). Without it the torques follow the state and the rotation
       GP learns their effect biased low (measured: the U2 -> phi_dot gain 0.22 against
       the true 0.31). Yaw gets a tenth: 40 rad/s^2 there asks 0.5 N m of U4, beyond
       the rotors, which then saturate and lift the vehicle away (measured: the
       cascade climbed 1 km). The translation controls need no excitation of their
       own: ux, uy are the attitude's thrust direction (plant.ux, plant.uy), which this
       already moves; exciting the translation commands as well (2 m/s^2) gave the
       170-point GP a bias of 2.5 to 4.6 mm/s per sample in d_z_dot at hover. -->
  <component name="dither" type="gaussian_noise">
    <parameter name="sigma1" value="30"/>
    <parameter name="sigma2" value="30"/>
    <parameter name="sigma3" value="3"/>
  </component>
  <component name="tctrl" type="baseline_translation" period="0.01">
    <!-- 8 m/s on a 5 m circle needs 12.8 m/s^2 of centripetal acceleration: a tilt
         of 0.92 rad. -->
    <parameter name="max_tilt" value="1.1"/>
  </component>
  <component name="actrl" type="baseline_attitude" period="0.01"/>

  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot"/>
  <bus from="ref" to="tctrl" variables="x_ref x_dot_ref x_ddot_ref y_ref y_dot_ref y_ddot_ref z_ref z_dot_ref z_ddot_ref"/>
  <connection from="ref.psi_ref" to="tctrl.psi_d"/>
  <bus from="plant" to="actrl" variables="phi phi_dot theta theta_dot psi psi_dot"/>
  <bus from="tctrl" to="actrl" variables="phi_d theta_d"/>
  <connection from="ref.psi_ref" to="actrl.psi_d"/>
  <bus from="tctrl" to="plant" variables="U1"/>
  <bus from="actrl" to="plant" variables="U2 U3 U4"/>
  <connection from="dither.w1" to="actrl.phi_ddot_excitation"/>
  <connection from="dither.w2" to="actrl.theta_ddot_excitation"/>
  <connection from="dither.w3" to="actrl.psi_ddot_excitation"/>
  <connection from="noise.w1" to="plant.eps_x"/>
  <connection from="noise.w2" to="plant.eps_y"/>
  <connection from="noise.w3" to="plant.eps_z"/>
  <connection from="noise.w4" to="plant.eps_phi"/>
  <connection from="noise.w5" to="plant.eps_theta"/>
  <connection from="noise.w6" to="plant.eps_psi"/>

  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
  <metric name="psi" output="plant.psi" reference="ref.psi_ref"/>

  <dataset name="translation" period="0.01">
    <state variable="plant.x"/>
    <state variable="plant.x_dot"/>
    <state variable="plant.y"/>
    <state variable="plant.y_dot"/>
    <state variable="plant.z"/>
    <state variable="plant.z_dot"/>
    <control variable="plant.U1_applied" name="U1"/>
    <control variable="plant.ux"/>
    <control variable="plant.uy"/>
  </dataset>
  <dataset name="rotation" period="0.01">
    <state variable="plant.phi"/>
    <state variable="plant.phi_dot"/>
    <state variable="plant.theta"/>
    <state variable="plant.theta_dot"/>
    <state variable="plant.psi"/>
    <state variable="plant.psi_dot"/>
    <control variable="plant.U2_applied" name="U2"/>
    <control variable="plant.U3_applied" name="U3"/>
    <control variable="plant.U4_applied" name="U4"/>
  </dataset>
</scenario>
