<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TbStair" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a03}"
  description="A counter that steps every second and ends the simulation at 10"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="TbStair" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="TbStair" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="counter" valueReference="1" causality="output" variability="discrete" initial="exact"><Integer start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>
