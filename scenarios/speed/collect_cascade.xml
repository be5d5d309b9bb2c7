<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/collect_cascade.xml - what it shows: the training data of the speed study's
  attitude-aware translation model (models/cascade.xml, flown by gpmpc_cascade.xml).
  As collect.xml, a 5 m circle accelerating from rest to 9 m/s over 90 s, but:
  - the attitude is flown by the loop the study flies, baseline_attitude (PD) with
    kp_att = 900 / s^2, kd_att = 54 / s (30 rad/s, damping 0.9);
  - the commanded accelerations are excited (0.5 m/s^2), not the torques;
  - the dataset "cascade" records the attitude with the velocities, and as controls the
    commanded thrust direction (tctrl.ux, tctrl.uy), not the flown one. A model
    trained on it predicts how the attitude loop follows a command, which eq. (5) alone
    takes as reached at once.
  Over the GP-MPC rotation controller (torque weights 0.01) the same data gave a model
  whose d_phi_dot missed by 0.07-0.33 rad/s per sample (the noise is 0.02): that
  controller's torques saturate, and a 10-input GP on 400 points does not follow them.
  `gpmpc collect scenarios/speed/collect_cascade.xml -o DIR`; models/README.md trains
  on the result.
-->
<scenario name="speed_collect_cascade">
  <description>Baseline cascade (PD attitude at 30 rad/s) on a 5 m circle, accelerating from rest to 9 m/s over 90 s, with excited translation commands, sampling the cascade model's training data.</description>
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
  <!-- Excitation of the commanded accelerations [m/s^2] (standard deviations), so the
       commanded thrust direction moves apart from the flown one and the model can
       tell the attitude loop's response from the state's own motion. 2 m/s^2 gave
       1.4-1.6 times the hold-out error on the rates (measured over kp_att = 225). -->
  <component name="dither" type="gaussian_noise">
    <parameter name="sigma1" value="0.5"/>
    <parameter name="sigma2" value="0.5"/>
    <parameter name="sigma3" value="0.5"/>
  </component>
  <component name="tctrl" type="baseline_translation" period="0.01">
    <!-- 8 m/s on a 5 m circle needs 12.8 m/s^2 of centripetal acceleration: a tilt
         of 0.92 rad. -->
    <parameter name="max_tilt" value="1.1"/>
  </component>
  <component name="actrl" type="baseline_attitude" period="0.01">
    <parameter name="kp_att" value="900"/>
    <parameter name="kd_att" value="54"/>
  </component>

  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot"/>
  <bus from="ref" to="tctrl" variables="x_ref x_dot_ref x_ddot_ref y_ref y_dot_ref y_ddot_ref z_ref z_dot_ref z_ddot_ref"/>
  <connection from="ref.psi_ref" to="tctrl.psi_d"/>
  <bus from="plant" to="actrl" variables="phi phi_dot theta theta_dot psi psi_dot"/>
  <bus from="tctrl" to="actrl" variables="phi_d theta_d"/>
  <connection from="ref.psi_ref" to="actrl.psi_d"/>
  <bus from="tctrl" to="plant" variables="U1"/>
  <bus from="actrl" to="plant" variables="U2 U3 U4"/>
  <connection from="dither.w1" to="tctrl.ax_excitation"/>
  <connection from="dither.w2" to="tctrl.ay_excitation"/>
  <connection from="dither.w3" to="tctrl.az_excitation"/>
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

  <dataset name="cascade" period="0.01">
    <state variable="plant.x"/>
    <state variable="plant.x_dot"/>
    <state variable="plant.y"/>
    <state variable="plant.y_dot"/>
    <state variable="plant.z"/>
    <state variable="plant.z_dot"/>
    <state variable="plant.phi"/>
    <state variable="plant.phi_dot"/>
    <state variable="plant.theta"/>
    <state variable="plant.theta_dot"/>
    <control variable="plant.U1_applied" name="U1"/>
    <control variable="tctrl.ux" name="ux"/>
    <control variable="tctrl.uy" name="uy"/>
  </dataset>
</scenario>
