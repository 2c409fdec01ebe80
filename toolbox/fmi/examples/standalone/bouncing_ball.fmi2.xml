<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TbBouncingBall" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a01}"
  description="A ball bouncing on the floor, with a clock-like tick" generationTool="hand-written"
  variableNamingConvention="flat" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="TbBouncingBall" completedIntegratorStepNotNeeded="true"
    canGetAndSetFMUstate="true"/>
  <CoSimulation modelIdentifier="TbBouncingBall" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real unit="s"/></ScalarVariable>
    <ScalarVariable name="h" valueReference="1" causality="output" variability="continuous" initial="exact" description="height"><Real unit="m" start="1"/></ScalarVariable>
    <ScalarVariable name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real unit="m/s" derivative="2"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="3" causality="output" variability="continuous" initial="exact" description="velocity"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real unit="m/s2" derivative="4"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s2" start="9.81"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="6" causality="parameter" variability="tunable" initial="exact" description="coefficient of restitution"><Real start="0.7" min="0.5" max="1"/></ScalarVariable>
    <ScalarVariable name="v_min" valueReference="7" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s" start="0.1"/></ScalarVariable>
    <ScalarVariable name="tick" valueReference="8" causality="parameter" variability="fixed" initial="exact"><Real unit="s" start="0.137"/></ScalarVariable>
    <ScalarVariable name="ticks" valueReference="9" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/><Unknown index="4"/><Unknown index="10"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="5"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="5"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
