<?xml version="1.0" encoding="UTF-8"?>
<!-- Template for tests/fmi3probe/build.py: the braced names are filled per build; value references match
     probe.c. -->
<fmiModelDescription fmiVersion="3.0" modelName="{identifier}" instantiationToken="{{flexsat-tests-fmi3probe}}"
    description="64-bit integers, ending the simulation, rejections, get errors (C, FMI 3.0 CS)"
    generationTool="flexsat tests/fmi3probe">
  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUState="true" canSerializeFMUState="false"{fixed_step}/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int64 name="i_in" valueReference="1" causality="input" variability="discrete" start="9223372036854775807"/>
    <Int64 name="i_out" valueReference="2" causality="output" variability="discrete" initial="calculated"/>
    <UInt64 name="u_in" valueReference="3" causality="input" variability="discrete" start="18446744073709551615"/>
    <UInt64 name="u_out" valueReference="4" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="steps" valueReference="5" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="x" valueReference="6" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="end_time" valueReference="7" causality="parameter" variability="fixed" start="1e9"/>
    <Int32 name="end_mode" valueReference="8" causality="parameter" variability="fixed" start="0"/>
    <Float64 name="h_max" valueReference="9" causality="parameter" variability="fixed" start="1e9"/>
    <Int32 name="get_error" valueReference="10" causality="parameter" variability="fixed" start="0"/>
    <Int32 name="narrow" valueReference="11" causality="input" variability="discrete" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="6" dependencies=""/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="5"/>
    <InitialUnknown valueReference="6"/>
  </ModelStructure>
</fmiModelDescription>
