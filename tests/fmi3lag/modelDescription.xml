<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="lag3" instantiationToken="{6b1c0f3e-lag3-flexsat-tests}"
    generationTool="flexsat tests/fmi3lag">
  <CoSimulation modelIdentifier="lag3" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUState="true" canSerializeFMUState="false"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="a" valueReference="3" causality="parameter" variability="fixed" start="2"/>
    <Float64 name="x0" valueReference="4" causality="parameter" variability="fixed" start="1"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
