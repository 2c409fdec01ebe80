<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbVanDerPol" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a02}"
  description="Van der Pol oscillator" generationTool="hand-written" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbVanDerPol" needsCompletedIntegratorStep="true"
    providesDirectionalDerivatives="true" canGetAndSetFMUState="true"/>
  <CoSimulation modelIdentifier="TbVanDerPol" canHandleVariableCommunicationStepSize="true" hasEventMode="false"
    providesDirectionalDerivatives="true" canGetAndSetFMUState="true"/>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x0" valueReference="1" causality="output" variability="continuous" initial="exact" start="2"/>
    <Float64 name="der(x0)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1"/>
    <Float64 name="x1" valueReference="3" causality="output" variability="continuous" initial="exact" start="0"/>
    <Float64 name="der(x1)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="3"/>
    <Float64 name="mu" valueReference="5" causality="parameter" variability="fixed" start="1"/>
    <Boolean name="positive" valueReference="6" causality="output" variability="discrete" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/><Output valueReference="3"/><Output valueReference="6"/>
    <ContinuousStateDerivative valueReference="2"/><ContinuousStateDerivative valueReference="4"/>
    <InitialUnknown valueReference="2"/><InitialUnknown valueReference="4"/><InitialUnknown valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
