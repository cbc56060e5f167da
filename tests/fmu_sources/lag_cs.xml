<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lag" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f001}"
  description="first-order lag, exact co-simulation step (fxbench test FMU)" generationTool="fxbench tests"
  variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="lag_cs" canHandleVariableCommunicationStepSize="false"/>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.2" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="ctrl.u_in" valueReference="0" causality="input" variability="continuous" description="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="lag.y" valueReference="1" causality="output" variability="continuous" initial="exact" description="lag output"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="lag.tau" valueReference="2" causality="parameter" variability="fixed" description="time constant"><Real start="0.05" unit="s" min="1e-6"/></ScalarVariable>
    <ScalarVariable name="lag.K" valueReference="3" causality="parameter" variability="fixed" description="gain"><Real start="2"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/></Outputs>
  </ModelStructure>
</fmiModelDescription>
