<?xml version="1.0" encoding="UTF-8"?>
<!-- Template for tests/cfmu/build.py: the braced names are filled per build; value references match
     saturating_filter.c. -->
<fmiModelDescription fmiVersion="2.0" modelName="{model_identifier}" guid="{guid}"
    description="PZT amplifier: second-order low-pass filter with gain and output limit (C, FMI 2.0 CS)"
    generationTool="flexsat tests/cfmu" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{model_identifier}" canHandleVariableCommunicationStepSize="{variable_step}"
      canGetAndSetFMUstate="{state}" canSerializeFMUstate="{state}" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="saturating_filter.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.1" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"
        description="amplifier input (a commanded PZT voltage)">
      <Real unit="V" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"
        initial="calculated" description="amplifier output, clamp(x1, -limit, limit)">
      <Real unit="V"/>
    </ScalarVariable>
    <ScalarVariable name="gain" valueReference="2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="limit" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Real unit="V" start="100"/>
    </ScalarVariable>
    <ScalarVariable name="natural_frequency" valueReference="4" causality="parameter" variability="fixed"
        initial="exact">
      <Real unit="rad/s" start="314.15926535897932"/>
    </ScalarVariable>
    <ScalarVariable name="damping_ratio" valueReference="5" causality="parameter" variability="fixed"
        initial="exact">
      <Real unit="1" start="0.7"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
