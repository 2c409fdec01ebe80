<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbStair" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a03}"
  description="A counter that steps every second and ends the simulation at 10"
  generationTool="hand-written" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbStair" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="TbStair" canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="counter" valueReference="1" causality="output" variability="discrete" initial="exact" start="1"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="1"/></ModelStructure>
</fmiModelDescription>
