<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.chembt" Category="devices"
         xmlns="http://www.sila-standard.org" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
    <Identifier>Watchdog</Identifier>
    <DisplayName>Watchdog</DisplayName>
    <Description>The IKA's NAMUR watchdog: with no command for its time the device itself switches heater and motor off (mode 1) or falls back to its safe values (mode 2). A client keeps it fed with Keepalive; a client that goes away (or a link that fails) leaves the device to switch itself off.</Description>
    <Command>
        <Identifier>ArmWatchdog</Identifier>
        <DisplayName>Arm Watchdog</DisplayName>
        <Description>Set the safe values, then arm the watchdog.</Description>
        <Observable>No</Observable>
        <Parameter>
            <Identifier>Timeout</Identifier>
            <DisplayName>Timeout</DisplayName>
            <Description>Seconds without a command before the device acts (20 to 1500).</Description>
            <DataType><Constrained><DataType><Basic>Integer</Basic></DataType><Constraints><Unit><Label>s</Label><Factor>1</Factor><Offset>0</Offset><UnitComponent><SIUnit>Second</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Parameter>
        <Parameter>
            <Identifier>Mode</Identifier>
            <DisplayName>Mode</DisplayName>
            <Description>1: heater and motor off; 2: safe temperature and speed.</Description>
            <DataType><Basic>Integer</Basic></DataType>
        </Parameter>
        <Parameter>
            <Identifier>SafeTemperature</Identifier>
            <DisplayName>Safe Temperature</DisplayName>
            <Description>The safe temperature (mode 2).</Description>
            <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>°C</Label><Factor>1</Factor><Offset>273.15</Offset><UnitComponent><SIUnit>Kelvin</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Parameter>
        <Parameter>
            <Identifier>SafeSpeed</Identifier>
            <DisplayName>Safe Speed</DisplayName>
            <Description>The safe speed (mode 2).</Description>
            <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>rpm</Label><Factor>0.0166666666666667</Factor><Offset>0</Offset><UnitComponent><SIUnit>Second</SIUnit><Exponent>-1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Parameter>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier><Identifier>SetpointRefused</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>Keepalive</Identifier>
        <DisplayName>Keepalive</DisplayName>
        <Description>Talk to the device if it has not heard from the server for a third of the watchdog's time.</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>ResetDevice</Identifier>
        <DisplayName>Reset Device</DisplayName>
        <Description>Back to normal operating mode (clears a tripped watchdog; disarms it).</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Property>
        <Identifier>Armed</Identifier>
        <DisplayName>Armed</DisplayName>
        <Description>Whether the watchdog is armed.</Description>
        <Observable>No</Observable>
        <DataType><Basic>Boolean</Basic></DataType>
    </Property>
    <Property>
        <Identifier>WatchdogTimeout</Identifier>
        <DisplayName>Watchdog Timeout</DisplayName>
        <Description>The time the watchdog is (or will be) armed with.</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Integer</Basic></DataType><Constraints><Unit><Label>s</Label><Factor>1</Factor><Offset>0</Offset><UnitComponent><SIUnit>Second</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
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
