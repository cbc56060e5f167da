<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BadEstimator" guid="{5b1f0a6e-2c4d-4e8f-9a0b-bad0e571a7e0}"
  description="linear force estimate that crashes, fails, returns NaN, hangs or exits on purpose (fxbench test FMU)"
  generationTool="fxbench tests" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="bad_est" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="volt" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="amp" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="speed" valueReference="2" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="force" valueReference="3" causality="output" variability="discrete" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="c_volt" valueReference="4" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="c_amp" valueReference="5" causality="parameter" variability="fixed"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="c_speed" valueReference="6" causality="parameter" variability="fixed"><Real start="-3"/></ScalarVariable>
    <ScalarVariable name="fault_after" valueReference="7" causality="parameter" variability="fixed" description="time of the fault after the start [s]"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="fault_mode" valueReference="100" causality="parameter" variability="fixed" description="0 none, 1 segfault, 2 error status, 3 NaN, 4 hang, 5 exit(7)"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="fault_wheel" valueReference="101" causality="parameter" variability="fixed" description="0 every instance, 1..4 FL, FR, RL, RR (instance name suffix)"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="4" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
