<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Ball" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
  description="bouncing ball with a state event (fxbench test FMU)" generationTool="fxbench tests"
  variableNamingConvention="structured" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="ball_me"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="ball.h" valueReference="0" causality="local" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="ball.v" valueReference="1" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(ball.h)" valueReference="2" causality="local" variability="continuous"><Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="der(ball.v)" valueReference="3" causality="local" variability="continuous"><Real derivative="2"/></ScalarVariable>
    <ScalarVariable name="g" valueReference="4" causality="parameter" variability="fixed"><Real start="9.81"/></ScalarVariable>
    <ScalarVariable name="e" valueReference="5" causality="parameter" variability="tunable"><Real start="0.8" min="0" max="1"/></ScalarVariable>
    <ScalarVariable name="h_out" valueReference="6" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="7"/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="4"/></Derivatives>
    <InitialUnknowns><Unknown index="3"/><Unknown index="4"/><Unknown index="7"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
