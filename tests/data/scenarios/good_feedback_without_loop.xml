<scenario name="feedback_without_loop">
  <!-- The controller's U1 drives the plant's eps_z, and the plant's U1_applied (which
       depends on U1..U4 only, not on eps_z) drives the controller's z: the two components
       feed each other, but no output depends on itself. -->
  <experiment stop="1" step="0.01"/>
  <component name="plant" type="quadrotor"/>
  <component name="tctrl" type="baseline_translation" period="0.01"/>
  <connection from="tctrl.U1" to="plant.eps_z"/>
  <connection from="plant.U1_applied" to="tctrl.z"/>
</scenario>
