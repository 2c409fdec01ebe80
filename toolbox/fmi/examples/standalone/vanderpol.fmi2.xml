<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TbVanDerPol" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a02}"
  description="Van der Pol oscillator" generationTool="hand-written" variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="TbVanDerPol" completedIntegratorStepNotNeeded="false"
    providesDirectionalDerivative="true" canGetAndSetFMUstate="true"/>
  <CoSimulation modelIdentifier="TbVanDerPol" canHandleVariableCommunicationStepSize="true"
    providesDirectionalDerivative="true" canGetAndSetFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="1" causality="output" variability="continuous" initial="exact"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="der(x0)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="x1" valueReference="3" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(x1)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real derivative="4"/></ScalarVariable>
    <ScalarVariable name="mu" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="positive" valueReference="6" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/><Unknown index="4"/><Unknown index="7"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="5"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="5"/><Unknown index="7"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
