<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbResource" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a06}"
  description="Reads its output from resources/y.txt" generationTool="hand-written"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbResource" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="TbResource" canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="y" valueReference="1" causality="output" variability="discrete" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <InitialUnknown valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
