<?xml version="1.0" encoding="UTF-8"?>
<gp_model format="gpmpc-gp/1" scaling="none">
  <input name="a" offset="0" scale="1"/>
  <target name="f" offset="0" scale="1" log_signal_std="0" log_noise_std="-3">
    <log_lengthscale>0</log_lengthscale>
  </target>
  <training_inputs rows="3">
0.1
0.2
  </training_inputs>
  <training_targets rows="3">
1
2
3
  </training_targets>
</gp_model>
