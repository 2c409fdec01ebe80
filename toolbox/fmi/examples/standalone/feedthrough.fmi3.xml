<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="TbFeedthrough" instantiationToken="{1b0f2a1e-6d5c-4b47-9a51-0c2f8f6b7a04}"
  description="Every input copied to the output of its type" generationTool="hand-written"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="TbFeedthrough" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="TbFeedthrough" canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <TypeDefinitions>
    <EnumerationType name="Option">
      <Item name="first" value="1"/><Item name="second" value="2"/><Item name="third" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float32 name="Float32_input" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float32 name="Float32_output" valueReference="2" causality="output" variability="continuous"/>
    <Float64 name="Float64_input" valueReference="3" causality="input" variability="continuous" start="0"/>
    <Float64 name="Float64_output" valueReference="4" causality="output" variability="continuous"/>
    <Int8 name="Int8_input" valueReference="5" causality="input" variability="discrete" start="0"/>
    <Int8 name="Int8_output" valueReference="6" causality="output" variability="discrete"/>
    <UInt8 name="UInt8_input" valueReference="7" causality="input" variability="discrete" start="0"/>
    <UInt8 name="UInt8_output" valueReference="8" causality="output" variability="discrete"/>
    <Int16 name="Int16_input" valueReference="9" causality="input" variability="discrete" start="0"/>
    <Int16 name="Int16_output" valueReference="10" causality="output" variability="discrete"/>
    <UInt16 name="UInt16_input" valueReference="11" causality="input" variability="discrete" start="0"/>
    <UInt16 name="UInt16_output" valueReference="12" causality="output" variability="discrete"/>
    <Int32 name="Int32_input" valueReference="13" causality="input" variability="discrete" start="0"/>
    <Int32 name="Int32_output" valueReference="14" causality="output" variability="discrete"/>
    <UInt32 name="UInt32_input" valueReference="15" causality="input" variability="discrete" start="0"/>
    <UInt32 name="UInt32_output" valueReference="16" causality="output" variability="discrete"/>
    <Int64 name="Int64_input" valueReference="17" causality="input" variability="discrete" start="0"/>
    <Int64 name="Int64_output" valueReference="18" causality="output" variability="discrete"/>
    <UInt64 name="UInt64_input" valueReference="19" causality="input" variability="discrete" start="0"/>
    <UInt64 name="UInt64_output" valueReference="20" causality="output" variability="discrete"/>
    <Boolean name="Boolean_input" valueReference="21" causality="input" variability="discrete" start="false"/>
    <Boolean name="Boolean_output" valueReference="22" causality="output" variability="discrete"/>
    <String name="String_input" valueReference="23" causality="input" variability="discrete"><Start value=""/></String>
    <String name="String_output" valueReference="24" causality="output" variability="discrete"/>
    <Binary name="Binary_input" valueReference="25" causality="input" variability="discrete"><Start value=""/></Binary>
    <Binary name="Binary_output" valueReference="26" causality="output" variability="discrete"/>
    <Enumeration name="Enumeration_input" valueReference="27" causality="input" variability="discrete" declaredType="Option" start="1"/>
    <Enumeration name="Enumeration_output" valueReference="28" causality="output" variability="discrete" declaredType="Option"/>
    <Float64 name="Float64_tunable_parameter" valueReference="29" causality="parameter" variability="tunable" start="0"/>
    <Float64 name="Float64_fixed_parameter" valueReference="30" causality="parameter" variability="fixed" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies="1" dependenciesKind="dependent"/>
    <Output valueReference="4" dependencies="3" dependenciesKind="dependent"/>
    <Output valueReference="6" dependencies="5" dependenciesKind="dependent"/>
    <Output valueReference="8" dependencies="7" dependenciesKind="dependent"/>
    <Output valueReference="10" dependencies="9" dependenciesKind="dependent"/>
    <Output valueReference="12" dependencies="11" dependenciesKind="dependent"/>
    <Output valueReference="14" dependencies="13" dependenciesKind="dependent"/>
    <Output valueReference="16" dependencies="15" dependenciesKind="dependent"/>
    <Output valueReference="18" dependencies="17" dependenciesKind="dependent"/>
    <Output valueReference="20" dependencies="19" dependenciesKind="dependent"/>
    <Output valueReference="22" dependencies="21" dependenciesKind="dependent"/>
    <Output valueReference="24" dependencies="23" dependenciesKind="dependent"/>
    <Output valueReference="26" dependencies="25" dependenciesKind="dependent"/>
    <Output valueReference="28" dependencies="27" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="2" dependencies="1"/>
    <InitialUnknown valueReference="4" dependencies="3"/>
    <InitialUnknown valueReference="6" dependencies="5"/>
    <InitialUnknown valueReference="8" dependencies="7"/>
    <InitialUnknown valueReference="10" dependencies="9"/>
    <InitialUnknown valueReference="12" dependencies="11"/>
    <InitialUnknown valueReference="14" dependencies="13"/>
    <InitialUnknown valueReference="16" dependencies="15"/>
    <InitialUnknown valueReference="18" dependencies="17"/>
    <InitialUnknown valueReference="20" dependencies="19"/>
    <InitialUnknown valueReference="22" dependencies="21"/>
    <InitialUnknown valueReference="24" dependencies="23"/>
    <InitialUnknown valueReference="26" dependencies="25"/>
    <InitialUnknown valueReference="28" dependencies="27"/>
  </ModelStructure>
</fmiModelDescription>
