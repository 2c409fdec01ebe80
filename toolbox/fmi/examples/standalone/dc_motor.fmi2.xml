<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="DCMotor" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a07}"
  description="DC motor: armature circuit and shaft, voltage in, speed and current out"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="DCMotor" completedIntegratorStepNotNeeded="true"
    providesDirectionalDerivative="true" canGetAndSetFMUstate="true"/>
  <CoSimulation modelIdentifier="DCMotor" canHandleVariableCommunicationStepSize="true"
    providesDirectionalDerivative="true" canGetAndSetFMUstate="true"/>
  <UnitDefinitions>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="5" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="i" valueReference="1" causality="output" variability="continuous" initial="exact" description="armature current"><Real unit="A" start="0"/></ScalarVariable>
    <ScalarVariable name="der(i)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="w" valueReference="3" causality="output" variability="continuous" initial="exact" description="shaft speed"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="der(w)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real derivative="4"/></ScalarVariable>
    <ScalarVariable name="V" valueReference="5" causality="input" variability="continuous" description="armature voltage"><Real unit="V" start="0"/></ScalarVariable>
    <ScalarVariable name="R" valueReference="6" causality="parameter" variability="fixed" initial="exact" description="armature resistance, Ohm"><Real start="1" min="0"/></ScalarVariable>
    <ScalarVariable name="L" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="armature inductance, H"><Real start="0.5" min="1e-9"/></ScalarVariable>
    <ScalarVariable name="K" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="motor constant, N m/A"><Real start="0.01"/></ScalarVariable>
    <ScalarVariable name="J" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="rotor inertia, kg m2"><Real start="0.01" min="1e-12"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="viscous friction, N m s"><Real start="0.1" min="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies="2"/><Unknown index="4" dependencies="4"/></Outputs>
    <Derivatives><Unknown index="3" dependencies="2 4 6"/><Unknown index="5" dependencies="2 4"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="5"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
