<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="TbFeedthrough" guid="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a04}"
  description="Every input copied to the output of its type" generationTool="hand-written"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="TbFeedthrough" completedIntegratorStepNotNeeded="true"/>
  <CoSimulation modelIdentifier="TbFeedthrough" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions>
    <SimpleType name="Option"><Enumeration>
      <Item name="first" value="1"/><Item name="second" value="2"/><Item name="third" value="3"/>
    </Enumeration></SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="Float64_input" valueReference="3" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="Float64_output" valueReference="4" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="Int32_input" valueReference="13" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="Int32_output" valueReference="14" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="Boolean_input" valueReference="21" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="Boolean_output" valueReference="22" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
    <ScalarVariable name="String_input" valueReference="23" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <ScalarVariable name="String_output" valueReference="24" causality="output" variability="discrete" initial="calculated"><String/></ScalarVariable>
    <ScalarVariable name="Enumeration_input" valueReference="27" causality="input" variability="discrete"><Enumeration declaredType="Option" start="1"/></ScalarVariable>
    <ScalarVariable name="Enumeration_output" valueReference="28" causality="output" variability="discrete" initial="calculated"><Enumeration declaredType="Option"/></ScalarVariable>
    <ScalarVariable name="Float64_tunable_parameter" valueReference="29" causality="parameter" variability="tunable"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="Float64_fixed_parameter" valueReference="30" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3" dependencies="2" dependenciesKind="dependent"/><Unknown index="5" dependencies="4" dependenciesKind="dependent"/><Unknown index="7" dependencies="6" dependenciesKind="dependent"/><Unknown index="9" dependencies="8" dependenciesKind="dependent"/><Unknown index="11" dependencies="10" dependenciesKind="dependent"/></Outputs>
    <InitialUnknowns><Unknown index="3" dependencies="2"/><Unknown index="5" dependencies="4"/><Unknown index="7" dependencies="6"/><Unknown index="9" dependencies="8"/><Unknown index="11" dependencies="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
