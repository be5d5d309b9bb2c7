<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="signal" guid="{3fa93155-36bf-2de3-1f77-9ad051225c35}" description="sine plus step signal source" generationTool="gpmpc 0.1.0" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="sig" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" maxOutputDerivativeOrder="0" canInterpolateInputs="false" canRunAsynchronuously="false" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors, with their cause"/>
    <Category name="logStatusWarning" description="warnings"/>
  </LogCategories>
  <DefaultExperiment startTime="0"/>
  <ModelVariables>
    <ScalarVariable name="offset" valueReference="0" description="constant part" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="amplitude" valueReference="1" description="sine amplitude" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="frequency" valueReference="2" description="sine frequency" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" unit="Hz"/>
    </ScalarVariable>
    <ScalarVariable name="phase" valueReference="3" description="sine phase" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" unit="rad"/>
    </ScalarVariable>
    <ScalarVariable name="step_time" valueReference="4" description="time of the step" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="step_height" valueReference="5" description="height of the step (0: no step)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="6" description="signal value" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
