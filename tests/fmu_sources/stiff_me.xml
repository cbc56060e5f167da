<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="StiffLinear" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f002}"
  description="stiff linear system with a time event (fxbench test FMU)" generationTool="fxbench tests"
  variableNamingConvention="structured" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="stiff_me" completedIntegratorStepNotNeeded="true"/>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="0.05" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="drive.u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="plant.x1" valueReference="1" causality="local" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="plant.x2" valueReference="2" causality="local" variability="continuous" initial="exact"><Real start="-0.5"/></ScalarVariable>
    <ScalarVariable name="der(plant.x1)" valueReference="3" causality="local" variability="continuous"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="der(plant.x2)" valueReference="4" causality="local" variability="continuous"><Real derivative="3"/></ScalarVariable>
    <ScalarVariable name="sensor.y" valueReference="5" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="p.a11" valueReference="6" causality="parameter" variability="fixed"><Real start="-10000"/></ScalarVariable>
    <ScalarVariable name="p.a12" valueReference="7" causality="parameter" variability="fixed"><Real start="50"/></ScalarVariable>
    <ScalarVariable name="p.a21" valueReference="8" causality="parameter" variability="fixed"><Real start="20"/></ScalarVariable>
    <ScalarVariable name="p.a22" valueReference="9" causality="parameter" variability="fixed"><Real start="-5"/></ScalarVariable>
    <ScalarVariable name="p.b1" valueReference="10" causality="parameter" variability="fixed"><Real start="10000"/></ScalarVariable>
    <ScalarVariable name="p.b2" valueReference="11" causality="parameter" variability="fixed"><Real start="3"/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="12" causality="local" variability="discrete" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="p.t_switch" valueReference="13" causality="parameter" variability="fixed"><Real start="0.0205" unit="s"/></ScalarVariable>
    <ScalarVariable name="sensor.y2" valueReference="14" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="6"/><Unknown index="15"/></Outputs>
    <Derivatives><Unknown index="4"/><Unknown index="5"/></Derivatives>
    <InitialUnknowns><Unknown index="4"/><Unknown index="5"/><Unknown index="6"/><Unknown index="15"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
