<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/gpmpc_cascade.xml - what it shows: the speed study with a translation model
  that knows the attitude loop. gpmpc_translation with attitude_states = 1 reads phi,
  phi_dot, theta, theta_dot as well, and its GP (models/cascade.xml, 400 points from
  collect_cascade.xml) predicts them with the velocities, from the commanded thrust
  direction. Over the horizon the controller so sees the tilt lag behind its command,
  and leads it. The attitude is flown by the PD loop of the data (30 rad/s); the plant
  has its drag.
  Measured (seed 1), position RMS x / y / z: 0.19 / 0.21 / 0.04 cm at 2 m/s, 0.41 /
  0.36 / 0.09 cm at 5 m/s, 0.40 / 0.26 / 0.16 cm at 8 m/s; median solve 31 to 41 ms.
  nmpc_pd.xml flies the NMPC (no drag) over the same attitude loop: 15.7 / 15.1 / 11.5
  cm at 8 m/s, its best; README's speed study has the whole table.
-->
<scenario name="speed_gpmpc_cascade">
  <description>G-PMPC (H = 15, Taylor, Gauss-Newton) on the attitude-aware translation model over a PD attitude loop, 5 m circle at 8 m/s (ref.speed sets 2 or 5).</description>
  <experiment start="0" stop="20" step="0.01" seed="1"/>

  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="5"/>
    <parameter name="z_start" value="2"/>
  </component>
  <component name="ref" type="circle_reference">
    <parameter name="preview" value="15"/>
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
    <!-- phi, phi_dot, theta, theta_dot are states of the model: it predicts how the
         attitude loop follows the commanded thrust direction (ux, uy) -->
    <parameter name="attitude_states" value="1"/>
    <parameter name="model" value="models/cascade.xml"/>
    <!-- 150 ms: the attitude loop's response (30 rad/s) and the tilt it leads to.
         With the model of before the lifted lengthscale curb (Gauss-Newton, no Qvar):
         H = 5 lost the vehicle at 5 and 8 m/s, H = 8 flew 8 m/s at 2.1 / 2.3 / 0.8 cm,
         H = 10 lost it there (measured, seed 1). -->
    <parameter name="horizon" value="15"/>
    <parameter name="propagation" value="taylor"/>
    <!-- The predicted attitude's variance is weighed (V = 1 on all four): the model's
         roll is sharp, and far from the data it errs; without V the plans went there
         and lost the vehicle at 8 m/s (README, "Calibration"). lbfgs, as Gauss-Newton's
         Hessian model leaves out the curvature of tr(V Sigma): 19 evaluations a solve
         at 8 m/s against Gauss-Newton's 43. -->
    <parameter name="solver" value="lbfgs"/>
    <parameter name="Qvar_phi" value="1"/>
    <parameter name="Qvar_phi_dot" value="1"/>
    <parameter name="Qvar_theta" value="1"/>
    <parameter name="Qvar_theta_dot" value="1"/>
    <parameter name="max_tilt" value="1.1"/>
    <parameter name="Q_x" value="500"/>
    <parameter name="Q_y" value="500"/>
  </component>
  <component name="actrl" type="baseline_attitude" period="0.01">
    <!-- the attitude loop of the cascade model's data (collect_cascade.xml) -->
    <parameter name="kp_att" value="900"/>
    <parameter name="kd_att" value="54"/>
  </component>

  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot phi phi_dot theta theta_dot"/>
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

  <output file="speed_gpmpc_cascade.csv">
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
