<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.chembt" Category="devices"
         xmlns="http://www.sila-standard.org" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
    <Identifier>Weighing</Identifier>
    <DisplayName>Weighing</DisplayName>
    <Description>A scale: one reading with its stability flag and status (ok, overload, underload, error), and tare.</Description>
    <Command>
        <Identifier>ReadWeight</Identifier>
        <DisplayName>Read Weight</DisplayName>
        <Description>One reading of the scale.</Description>
        <Observable>No</Observable>
        <Response>
            <Identifier>Weight</Identifier>
            <DisplayName>Weight</DisplayName>
            <Description>The weight shown.</Description>
            <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>g</Label><Factor>0.001</Factor><Offset>0</Offset><UnitComponent><SIUnit>Kilogram</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
        </Response>
        <Response>
            <Identifier>Stable</Identifier>
            <DisplayName>Stable</DisplayName>
            <Description>False while the reading is still settling.</Description>
            <DataType><Basic>Boolean</Basic></DataType>
        </Response>
        <Response>
            <Identifier>Status</Identifier>
            <DisplayName>Status</DisplayName>
            <Description>ok, overload, underload or error, as the scale reports it.</Description>
            <DataType><Basic>String</Basic></DataType>
        </Response>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Command>
        <Identifier>Tare</Identifier>
        <DisplayName>Tare</DisplayName>
        <Description>Tare the scale (it answers nothing; the next reading shows whether it worked).</Description>
        <Observable>No</Observable>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Command>
    <Property>
        <Identifier>Resolution</Identifier>
        <DisplayName>Resolution</DisplayName>
        <Description>The scale's display step.</Description>
        <Observable>No</Observable>
        <DataType><Constrained><DataType><Basic>Real</Basic></DataType><Constraints><Unit><Label>g</Label><Factor>0.001</Factor><Offset>0</Offset><UnitComponent><SIUnit>Kilogram</SIUnit><Exponent>1</Exponent></UnitComponent></Unit></Constraints></Constrained></DataType>
    </Property>
    <Property>
        <Identifier>Profile</Identifier>
        <DisplayName>Profile</DisplayName>
        <Description>The timing class chembt's pouring controller assumes for this scale: ika (about 3 s late at 1 g) or balance (a fraction of a second late at 0.01 g).</Description>
        <Observable>No</Observable>
        <DataType><Basic>String</Basic></DataType>
    </Property>
    <DefinedExecutionError>
        <Identifier>DeviceNotAnswering</Identifier>
        <DisplayName>Device Not Answering</DisplayName>
        <Description>The instrument did not answer over its serial link (cable pulled, device off, garbled or missing replies); the message names the device and its port. The server keeps serving: the next command tries the link again.</Description>
    </DefinedExecutionError>
</Feature>
