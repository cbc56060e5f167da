<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="PointMass" instantiationToken="{8c4e810f-3df3-4a00-8276-176fa3c9f004}"
  description="point mass pushed by a force, exact co-simulation step (fxbench test FMU)" generationTool="fxbench tests"
  variableNamingConvention="structured">
  <CoSimulation modelIdentifier="mass_cs3" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="push.F" valueReference="1" causality="input" variability="continuous" start="0" unit="N"/>
    <Float64 name="body.s" valueReference="2" causality="output" variability="continuous" initial="exact" start="0" unit="m"/>
    <Float64 name="body.v" valueReference="3" causality="output" variability="continuous" initial="exact" start="1" unit="m/s"/>
    <Float64 name="body.m" valueReference="4" causality="parameter" variability="fixed" start="2" unit="kg" min="1e-9"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <Output valueReference="3"/>
  </ModelStructure>
</fmiModelDescription>
