<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbBouncingBall" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a01}"
  description="A ball bouncing on the floor, with a clock-like tick" generationTool="hand-written"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbBouncingBall" needsCompletedIntegratorStep="false"
    canGetAndSetFMUState="true"/>
  <CoSimulation modelIdentifier="TbBouncingBall" canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="3" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="h" valueReference="1" causality="output" variability="continuous" initial="exact" start="1" unit="m" description="height"/>
    <Float64 name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated" derivative="1" unit="m/s"/>
    <Float64 name="v" valueReference="3" causality="output" variability="continuous" initial="exact" start="0" unit="m/s" description="velocity"/>
    <Float64 name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated" derivative="3" unit="m/s2"/>
    <Float64 name="g" valueReference="5" causality="parameter" variability="fixed" start="9.81" unit="m/s2"/>
    <Float64 name="e" valueReference="6" causality="parameter" variability="tunable" start="0.7" min="0.5" max="1" description="coefficient of restitution"/>
    <Float64 name="v_min" valueReference="7" causality="parameter" variability="fixed" start="0.1" unit="m/s"/>
    <Float64 name="tick" valueReference="8" causality="parameter" variability="fixed" start="0.137" unit="s"/>
    <Int32 name="ticks" valueReference="9" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/><Output valueReference="3"/><Output valueReference="9"/>
    <ContinuousStateDerivative valueReference="2"/><ContinuousStateDerivative valueReference="4"/>
    <InitialUnknown valueReference="2"/><InitialUnknown valueReference="4"/>
    <EventIndicator valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
