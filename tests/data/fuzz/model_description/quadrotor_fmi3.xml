<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="quadrotor" instantiationToken="{dcd3ecfc-35fe-7180-5017-c64f27159427}" description="12-state quadrotor plant with rotor saturation, integrated by CVODE" generationTool="gpmpc 0.1.0">
  <CoSimulation modelIdentifier="q3" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" maxOutputDerivativeOrder="0" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.m.s"><BaseUnit kg="1" m="2" s="-1"/></Unit>
    <Unit name="N.m.s2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N.s2"><BaseUnit kg="1" m="1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="rad/s2"><BaseUnit s="-2" rad="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors, with their cause"/>
    <Category name="logStatusWarning" description="warnings"/>
  </LogCategories>
  <DefaultExperiment startTime="0" tolerance="1e-06" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="m" valueReference="0" description="mass" causality="parameter" variability="fixed" initial="exact" unit="kg" start="0.65"/>
    <Float64 name="g" valueReference="1" description="gravitational acceleration" causality="parameter" variability="fixed" initial="exact" unit="m/s2" start="9.81"/>
    <Float64 name="Ixx" valueReference="2" description="roll moment of inertia" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.0075"/>
    <Float64 name="Iyy" valueReference="3" description="pitch moment of inertia" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.0075"/>
    <Float64 name="Izz" valueReference="4" description="yaw moment of inertia" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.013"/>
    <Float64 name="l" valueReference="5" description="arm length, centre to rotor axis" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.23"/>
    <Float64 name="Jr" valueReference="6" description="rotor moment of inertia" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="6e-05"/>
    <Float64 name="b" valueReference="7" description="rotor thrust factor" causality="parameter" variability="fixed" initial="exact" unit="N.s2" start="3.13e-05"/>
    <Float64 name="d" valueReference="8" description="rotor drag-torque factor" causality="parameter" variability="fixed" initial="exact" unit="N.m.s2" start="7.5e-07"/>
    <Float64 name="Omega_max" valueReference="9" description="maximum rotor speed" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="451"/>
    <Float64 name="Kt_x" valueReference="10" description="translational drag along x" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.1"/>
    <Float64 name="Kt_y" valueReference="11" description="translational drag along y" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.1"/>
    <Float64 name="Kt_z" valueReference="12" description="translational drag along z" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.1"/>
    <Float64 name="Kr_phi" valueReference="13" description="rotational drag in roll" causality="parameter" variability="fixed" initial="exact" unit="N.m.s" start="0.1"/>
    <Float64 name="Kr_theta" valueReference="14" description="rotational drag in pitch" causality="parameter" variability="fixed" initial="exact" unit="N.m.s" start="0.1"/>
    <Float64 name="Kr_psi" valueReference="15" description="rotational drag in yaw" causality="parameter" variability="fixed" initial="exact" unit="N.m.s" start="0.1"/>
    <Float64 name="x_start" valueReference="16" description="initial E-frame position x" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="x_dot_start" valueReference="17" description="initial E-frame velocity along x" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="y_start" valueReference="18" description="initial E-frame position y" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="y_dot_start" valueReference="19" description="initial E-frame velocity along y" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="z_start" valueReference="20" description="initial E-frame position z (up)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="z_dot_start" valueReference="21" description="initial E-frame velocity along z" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="phi_start" valueReference="22" description="initial roll angle" causality="parameter" variability="fixed" initial="exact" unit="rad" start="0"/>
    <Float64 name="phi_dot_start" valueReference="23" description="initial roll rate" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <Float64 name="theta_start" valueReference="24" description="initial pitch angle" causality="parameter" variability="fixed" initial="exact" unit="rad" start="0"/>
    <Float64 name="theta_dot_start" valueReference="25" description="initial pitch rate" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <Float64 name="psi_start" valueReference="26" description="initial yaw angle" causality="parameter" variability="fixed" initial="exact" unit="rad" start="0"/>
    <Float64 name="psi_dot_start" valueReference="27" description="initial yaw rate" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <String name="solver" valueReference="28" description="CVODE method: bdf (Newton, dense LU, analytic Jacobian) or adams (fixed point)" causality="parameter" variability="fixed" initial="exact"><Start value="adams"/></String>
    <Float64 name="rtol" valueReference="29" description="CVODE relative tolerance" causality="parameter" variability="fixed" initial="exact" start="1e-06"/>
    <Float64 name="atol" valueReference="30" description="CVODE absolute tolerance (state units)" causality="parameter" variability="fixed" initial="exact" start="1e-06"/>
    <Int32 name="max_order" valueReference="31" description="CVODE maximum order: 1..5 for bdf, 1..12 for adams, 0 for the method's maximum" causality="parameter" variability="fixed" initial="exact" start="0"/>
    <Float64 name="max_step" valueReference="32" description="CVODE maximum internal step; 0 for no limit" causality="parameter" variability="fixed" initial="exact" unit="s" start="0"/>
    <Int32 name="max_num_steps" valueReference="33" description="CVODE maximum internal steps per communication step" causality="parameter" variability="fixed" initial="exact" start="5000"/>
    <Float64 name="U1" valueReference="34" description="commanded total thrust" causality="input" variability="continuous" unit="N" start="0"/>
    <Float64 name="U2" valueReference="35" description="commanded roll force b(w4-w2)" causality="input" variability="continuous" unit="N" start="0"/>
    <Float64 name="U3" valueReference="36" description="commanded pitch force b(w3-w1)" causality="input" variability="continuous" unit="N" start="0"/>
    <Float64 name="U4" valueReference="37" description="commanded yaw torque" causality="input" variability="continuous" unit="N.m" start="0"/>
    <Float64 name="eps_x" valueReference="38" description="disturbance acceleration along x" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="eps_y" valueReference="39" description="disturbance acceleration along y" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="eps_z" valueReference="40" description="disturbance acceleration along z" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="eps_phi" valueReference="41" description="disturbance roll acceleration" causality="input" variability="continuous" unit="rad/s2" start="0"/>
    <Float64 name="eps_theta" valueReference="42" description="disturbance pitch acceleration" causality="input" variability="continuous" unit="rad/s2" start="0"/>
    <Float64 name="eps_psi" valueReference="43" description="disturbance yaw acceleration" causality="input" variability="continuous" unit="rad/s2" start="0"/>
    <Float64 name="x" valueReference="44" description="E-frame position x" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="x_dot" valueReference="45" description="E-frame velocity along x" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="y" valueReference="46" description="E-frame position y" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="y_dot" valueReference="47" description="E-frame velocity along y" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="z" valueReference="48" description="E-frame position z (up)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="z_dot" valueReference="49" description="E-frame velocity along z" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="phi" valueReference="50" description="roll angle" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="phi_dot" valueReference="51" description="roll rate" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="theta" valueReference="52" description="pitch angle" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="theta_dot" valueReference="53" description="pitch rate" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="psi" valueReference="54" description="yaw angle" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="psi_dot" valueReference="55" description="yaw rate" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="U1_applied" valueReference="56" description="thrust the rotors deliver" causality="output" variability="discrete" initial="calculated" unit="N"/>
    <Float64 name="U2_applied" valueReference="57" description="roll force the rotors deliver" causality="output" variability="discrete" initial="calculated" unit="N"/>
    <Float64 name="U3_applied" valueReference="58" description="pitch force the rotors deliver" causality="output" variability="discrete" initial="calculated" unit="N"/>
    <Float64 name="U4_applied" valueReference="59" description="yaw torque the rotors deliver" causality="output" variability="discrete" initial="calculated" unit="N.m"/>
    <Float64 name="Omega1" valueReference="60" description="speed of rotor 1" causality="output" variability="discrete" initial="calculated" unit="rad/s"/>
    <Float64 name="Omega2" valueReference="61" description="speed of rotor 2" causality="output" variability="discrete" initial="calculated" unit="rad/s"/>
    <Float64 name="Omega3" valueReference="62" description="speed of rotor 3" causality="output" variability="discrete" initial="calculated" unit="rad/s"/>
    <Float64 name="Omega4" valueReference="63" description="speed of rotor 4" causality="output" variability="discrete" initial="calculated" unit="rad/s"/>
    <Float64 name="Omega_R" valueReference="64" description="-Omega1+Omega2-Omega3+Omega4" causality="output" variability="discrete" initial="calculated" unit="rad/s"/>
    <Boolean name="saturated" valueReference="65" description="true when a rotor speed was clamped to [0, Omega_max] in this step" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="ux" valueReference="66" description="horizontal thrust direction of the attitude, cos(phi)sin(theta)cos(psi)+sin(phi)sin(psi) (eq. 6)" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="uy" valueReference="67" description="horizontal thrust direction of the attitude, cos(phi)sin(theta)sin(psi)-sin(phi)cos(psi) (eq. 6)" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="time" valueReference="68" description="simulation time" causality="independent" variability="continuous" unit="s"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="44" dependencies=""/>
    <Output valueReference="45" dependencies=""/>
    <Output valueReference="46" dependencies=""/>
    <Output valueReference="47" dependencies=""/>
    <Output valueReference="48" dependencies=""/>
    <Output valueReference="49" dependencies=""/>
    <Output valueReference="50" dependencies=""/>
    <Output valueReference="51" dependencies=""/>
    <Output valueReference="52" dependencies=""/>
    <Output valueReference="53" dependencies=""/>
    <Output valueReference="54" dependencies=""/>
    <Output valueReference="55" dependencies=""/>
    <Output valueReference="56" dependencies="34 35 36 37"/>
    <Output valueReference="57" dependencies="34 35 36 37"/>
    <Output valueReference="58" dependencies="34 35 36 37"/>
    <Output valueReference="59" dependencies="34 35 36 37"/>
    <Output valueReference="60" dependencies="34 35 36 37"/>
    <Output valueReference="61" dependencies="34 35 36 37"/>
    <Output valueReference="62" dependencies="34 35 36 37"/>
    <Output valueReference="63" dependencies="34 35 36 37"/>
    <Output valueReference="64" dependencies="34 35 36 37"/>
    <Output valueReference="65" dependencies="34 35 36 37"/>
    <Output valueReference="66" dependencies=""/>
    <Output valueReference="67" dependencies=""/>
    <InitialUnknown valueReference="44"/>
    <InitialUnknown valueReference="45"/>
    <InitialUnknown valueReference="46"/>
    <InitialUnknown valueReference="47"/>
    <InitialUnknown valueReference="48"/>
    <InitialUnknown valueReference="49"/>
    <InitialUnknown valueReference="50"/>
    <InitialUnknown valueReference="51"/>
    <InitialUnknown valueReference="52"/>
    <InitialUnknown valueReference="53"/>
    <InitialUnknown valueReference="54"/>
    <InitialUnknown valueReference="55"/>
    <InitialUnknown valueReference="56"/>
    <InitialUnknown valueReference="57"/>
    <InitialUnknown valueReference="58"/>
    <InitialUnknown valueReference="59"/>
    <InitialUnknown valueReference="60"/>
    <InitialUnknown valueReference="61"/>
    <InitialUnknown valueReference="62"/>
    <InitialUnknown valueReference="63"/>
    <InitialUnknown valueReference="64"/>
    <InitialUnknown valueReference="65"/>
    <InitialUnknown valueReference="66"/>
    <InitialUnknown valueReference="67"/>
  </ModelStructure>
</fmiModelDescription>
