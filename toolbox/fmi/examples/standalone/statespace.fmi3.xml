<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbStateSpace" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a05}"
  description="n first-order lags x' = u - x, y = k x; n is a structural parameter"
  generationTool="hand-written" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbStateSpace" needsCompletedIntegratorStep="false"
    providesDirectionalDerivatives="true" canGetAndSetFMUState="true"/>
  <CoSimulation modelIdentifier="TbStateSpace" canHandleVariableCommunicationStepSize="true" hasEventMode="false"
    providesDirectionalDerivatives="true" canGetAndSetFMUState="true"/>
  <DefaultExperiment startTime="0" stopTime="5" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="3" min="1" max="8"/>
    <Float64 name="k" valueReference="2" causality="parameter" variability="tunable" start="2"/>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" start="0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="x" valueReference="4" causality="local" variability="continuous" initial="exact" start="0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="5" causality="local" variability="continuous" initial="calculated" derivative="4">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="y" valueReference="6" causality="output" variability="continuous" initial="calculated">
      <Dimension valueReference="1"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies=""/>
    <ContinuousStateDerivative valueReference="5"/>
    <InitialUnknown valueReference="6"/>
    <InitialUnknown valueReference="5"/>
  </ModelStructure>
</fmiModelDescription>
