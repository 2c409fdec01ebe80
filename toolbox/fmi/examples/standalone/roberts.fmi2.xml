<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TbRoberts" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a11}"
  description="Robertson's stiff chemical kinetics" generationTool="hand-written"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="TbRoberts" completedIntegratorStepNotNeeded="true"/>
  <DefaultExperiment startTime="0" stopTime="40" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="r1" valueReference="1" causality="output" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="der(r1)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="r2" valueReference="3" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(r2)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real derivative="4"/></ScalarVariable>
    <ScalarVariable name="r3" valueReference="5" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(r3)" valueReference="6" causality="local" variability="continuous" initial="calculated"><Real derivative="6"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/><Unknown index="4"/><Unknown index="6"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="5"/><Unknown index="7"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="5"/><Unknown index="7"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
