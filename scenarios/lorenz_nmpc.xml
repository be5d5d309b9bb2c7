<?xml version="1.0" encoding="UTF-8"?>
<!--
  lorenz_nmpc.xml - what it shows: the paper's task flown by nominal MPC, the baseline
  that GP-MPC is measured against. Both subsystems are controlled by MPC on the
  deterministic model of eqs. (5) and (7) (RK4 over each 10 ms sample, the controllers'
  own physical parameters, here the plant's), with the cost of eq. (18) and its
  gradient (NLopt L-BFGS), horizon H = 1. The reference is
  the Lorenz attractor of lorenz_cascade.xml, previewing one controller sample; the
  paper's disturbance, zero-mean unit-variance white noise, acts on all six degrees of
  freedom (m/s^2 and rad/s^2). The run prints the tracking errors and the solvers'
  times and writes lorenz_nmpc.csv.
-->
<scenario name="lorenz_nmpc">
  <description>Nominal MPC (model of eqs. 5 and 7, H = 1) tracking the Lorenz reference for 100 s under unit-variance noise.</description>
  <experiment start="0" stop="100" step="0.01" seed="1"/>

  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="-0.24513437709485483"/>
    <parameter name="y_start" value="-0.18719364353772783"/>
    <parameter name="z_start" value="1.9845429090893376"/>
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
  <component name="tctrl" type="nmpc_translation" period="0.01">
    <parameter name="horizon" value="1"/>
    <parameter name="solver" value="lbfgs"/>
  </component>
  <component name="actrl" type="nmpc_rotation" period="0.01">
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

  <output file="lorenz_nmpc.csv">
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
