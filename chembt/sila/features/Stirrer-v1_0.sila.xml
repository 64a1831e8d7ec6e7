<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.chembt" Category="devices"
         xmlns="http://www.sila-standard.org" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
    <Identifier>Stirrer</Identifier>
    <DisplayName>Stirrer</DisplayName>
    <Description>Turns a stir bar in the vessel standing on the device.</Description>
    <Command>
        <Identifier>SetStirSpeed</Identifier>
        <DisplayName>Set Stir Speed</DisplayName>
        <Description>Write the speed setpoint and read it back; the motor is not switched.</Description>
        <Observable>No</Observable>
        <Parameter>
            <Identifier>Speed</Identifier>
            <DisplayName>Speed</DisplayName>
            <Description>The stir speed.</Description>
            <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>rpm</Label><Factor>0.0166666666666667</Factor><Offset>0</Offset><UnitComponent><SIUnit>Second</SIUnit><Exponent>-1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Parameter>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier><Identifier>SetpointRefused</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>StartStirrer</Identifier>
        <DisplayName>Start Stirrer</DisplayName>
        <Description>Motor on; the device watchdog is armed first.</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>StopStirrer</Identifier>
        <DisplayName>Stop Stirrer</DisplayName>
        <Description>Motor off.</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Property>
        <Identifier>StirSpeed</Identifier>
        <DisplayName>Stir Speed</DisplayName>
        <Description>The measured speed.</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>rpm</Label><Factor>0.0166666666666667</Factor><Offset>0</Offset><UnitComponent><SIUnit>Second</SIUnit><Exponent>-1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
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
