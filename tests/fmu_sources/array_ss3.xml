<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="ArrayStateSpace" instantiationToken="{4f1b2c3d-5e6f-4a7b-8c9d-0e1f2a3b4c5d}"
  description="linear state space dx/dt = A x + B u, y = C x with array states, inputs, outputs and parameters (fxbench test FMU)"
  generationTool="fxbench tests" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="array_ss3" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="array_ss3" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="A" valueReference="1" causality="parameter" variability="tunable" start="-1 2 0 -2 -1 0 0 0 -3" description="system matrix">
      <Dimension start="3"/><Dimension start="3"/>
    </Float64>
    <Float64 name="B" valueReference="2" causality="parameter" variability="tunable" start="1 0 0 0 0 1" description="input matrix">
      <Dimension start="3"/><Dimension start="2"/>
    </Float64>
    <Float64 name="C" valueReference="3" causality="parameter" variability="tunable" start="1 0 0 0 1 1" description="output matrix">
      <Dimension start="2"/><Dimension start="3"/>
    </Float64>
    <Float64 name="u" valueReference="4" causality="input" variability="continuous" start="0 0" description="inputs">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="x" valueReference="5" causality="local" variability="continuous" initial="exact" start="1 0 -1" description="states">
      <Dimension start="3"/>
    </Float64>
    <Float64 name="der(x)" valueReference="6" causality="local" variability="continuous" derivative="5">
      <Dimension start="3"/>
    </Float64>
    <Float64 name="y" valueReference="7" causality="output" variability="continuous" description="outputs">
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="7"/>
    <ContinuousStateDerivative valueReference="6"/>
    <InitialUnknown valueReference="6"/>
    <InitialUnknown valueReference="7"/>
  </ModelStructure>
</fmiModelDescription>
