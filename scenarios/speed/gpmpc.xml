<?xml version="1.0" encoding="UTF-8"?>
<!--
  speed/gpmpc.xml - what it shows: the speed study's GP-MPC. G-PMPC (H = 1) flies a 5 m
  circle at 2 m height, ramping up to ref.speed (8 m/s; set 2 or 5) over 4 s, on GP
  models trained on speed/collect.xml: the translation model on velocities and
  controls only, a sparse GP on all 10,000 rows (models/translation_velocity.xml,
  100 inducing points). The plant has its drag;
  compare with nmpc.xml, whose model assumes none.
  Measured (seed 1), position RMS x / y / z: 6.9 / 7.2 / 0.6 cm at 2 m/s, 13.4 / 12.6 /
  4.5 cm at 5 m/s, 15.9 / 15.4 / 10.1 cm at 8 m/s; nmpc.xml: 7.2 / 7.4 / 0.5, 13.6 /
  12.7 / 4.1, 16.1 / 15.4 / 10.6 cm. The two track alike: at H = 1 the error is the
  one-step controller's lag on the curving reference, which both share, more than the
  drag the NMPC does not know. A model of the translation alone cannot reach the
  target (GP-MPC <= 0.45 x NMPC at 8 m/s); README's speed study shows why (H = 3 and 5,
  an NMPC that knows the true drag), and gpmpc_cascade.xml, whose model has the tilt as
  a state, reaches it.
  With 170 points the GP mispredicted the vertical acceleration near hover and the
  vehicle sank at 2 and 5 m/s. 400 points did for the trainer of before; retrained
  today their d_z_dot is pure noise (sigma_f -> 0), the predicted vertical acceleration
  ignores U1, and the vehicle falls at 8 m/s. All rows, through the sparse GP, cover
  the speeds. The attitude controller's
  torque weights are 0.01 (not 1), as in nmpc.xml: with 1 it lagged the attitude
  that 8 m/s asks for (0.92 rad of tilt turning at 1.6 rad/s) and lost the vehicle.
-->
<scenario name="speed_gpmpc">
  <description>G-PMPC (H = 1) on GP models learned on the circle data (translation: sparse, all 10,000 rows), 5 m circle at 8 m/s (ref.speed sets 2 or 5).</description>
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
    <!-- cheap torques: the attitude must follow a tilt of 0.92 rad turning at 1.6 rad/s -->
    <parameter name="R_U2" value="0.01"/>
    <parameter name="R_U3" value="0.01"/>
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
