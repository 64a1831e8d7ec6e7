<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.chembt" Category="devices"
         xmlns="http://www.sila-standard.org" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
    <Identifier>HeaterControl</Identifier>
    <DisplayName>Heater Control</DisplayName>
    <Description>A hotplate's heater as chembt drives it: the setpoint, heater on and off, the probe in the medium and the heating plate read apart, and the limit the server refuses setpoints above. It complements org.silastandard/examples/TemperatureController/v1, which only sets a target and reads one temperature.</Description>
    <Command>
        <Identifier>SetTargetTemperature</Identifier>
        <DisplayName>Set Target Temperature</DisplayName>
        <Description>Write the setpoint of the regulated channel (probe or plate) and read it back; the heater is not switched.</Description>
        <Observable>No</Observable>
        <Parameter>
            <Identifier>TargetTemperature</Identifier>
            <DisplayName>Target Temperature</DisplayName>
            <Description>The setpoint.</Description>
            <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>°C</Label><Factor>1</Factor><Offset>273.15</Offset><UnitComponent><SIUnit>Kelvin</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Parameter>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier><Identifier>SetpointRefused</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>StartHeater</Identifier>
        <DisplayName>Start Heater</DisplayName>
        <Description>Heater on; the device watchdog is armed first (never heat without it).</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>StopHeater</Identifier>
        <DisplayName>Stop Heater</DisplayName>
        <Description>Heater off.</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Property>
        <Identifier>ProbeTemperature</Identifier>
        <DisplayName>Probe Temperature</DisplayName>
        <Description>The external probe in the medium (what a heat step regulates on).</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>°C</Label><Factor>1</Factor><Offset>273.15</Offset><UnitComponent><SIUnit>Kelvin</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Property>
    <Property>
        <Identifier>PlateTemperature</Identifier>
        <DisplayName>Plate Temperature</DisplayName>
        <Description>The heating plate itself.</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>°C</Label><Factor>1</Factor><Offset>273.15</Offset><UnitComponent><SIUnit>Kelvin</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Property>
    <Property>
        <Identifier>MaxTemperature</Identifier>
        <DisplayName>Max Temperature</DisplayName>
        <Description>The highest setpoint the server accepts: the lowest limit of the device and the vessels standing on it.</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>°C</Label><Factor>1</Factor><Offset>273.15</Offset><UnitComponent><SIUnit>Kelvin</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
    </Property>
    <DefinedExecutionError>
        <Identifier>DeviceNotAnswering</Identifier>
        <DisplayName>Device Not Answering</DisplayName>
        <Description>The instrument did not answer over its serial link (cable pulled, device off, garbled or missing replies); the message names the device and its port. The server keeps serving: the next command tries the link again.</Description>
    </DefinedExecutionError>
    <DefinedExecutionError>
        <Identifier>SetpointRefused</Identifier>
        <DisplayName>Setpoint Refused</DisplayName>
        <Description>The setpoint is outside what the device, or the vessel standing on it, may take (the lab layout's max_temperature of the device and of its vessels); nothing was sent to the device.</Description>
    </DefinedExecutionError>
</Feature>
