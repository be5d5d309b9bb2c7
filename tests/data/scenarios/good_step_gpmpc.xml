<?xml version="1.0" encoding="UTF-8"?>
<!-- G-PMPC on the shipped GP models (H = 1) holding the Lorenz start point, then a
     step of the reference; the test sets the step. -->
<scenario name="good_step_gpmpc">
  <description>GP-MPC step response.</description>
  <experiment start="0" stop="6" step="0.01" seed="1"/>
  <component name="plant" type="quadrotor">
    <parameter name="x_start" value="-0.245"/>
    <parameter name="y_start" value="-0.187"/>
    <parameter name="z_start" value="1.985"/>
  </component>
  <component name="ref" type="step_reference"><parameter name="preview" value="1"/></component>
  <component name="tctrl" type="gpmpc_translation" period="0.01">
    <parameter name="model" value="../../../scenarios/models/translation.xml"/>
  </component>
  <component name="actrl" type="gpmpc_rotation" period="0.01">
    <parameter name="model" value="../../../scenarios/models/rotation.xml"/>
  </component>
  <bus from="plant" to="tctrl" variables="x x_dot y y_dot z z_dot"/>
  <bus from="ref" to="tctrl" variables="x_ref_* y_ref_* z_ref_* x_dot_ref_* y_dot_ref_* z_dot_ref_*"/>
  <connection from="ref.psi_ref" to="tctrl.psi_d"/>
  <bus from="plant" to="actrl" variables="phi phi_dot theta theta_dot psi psi_dot"/>
  <bus from="tctrl" to="actrl" variables="phi_d theta_d"/>
  <connection from="ref.psi_ref" to="actrl.psi_d"/>
  <bus from="tctrl" to="plant" variables="U1"/>
  <bus from="actrl" to="plant" variables="U2 U3 U4"/>
  <metric name="x" output="plant.x" reference="ref.x_ref"/>
  <metric name="y" output="plant.y" reference="ref.y_ref"/>
  <metric name="z" output="plant.z" reference="ref.z_ref"/>
</scenario>
