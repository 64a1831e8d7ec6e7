<?xml version="1.0" encoding="utf-8" ?>
<Feature SiLA2Version="1.0" FeatureVersion="1.0" MaturityLevel="Draft" Originator="org.chembt" Category="devices"
         xmlns="http://www.sila-standard.org" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://www.sila-standard.org https://gitlab.com/SiLA2/sila_base/raw/master/schema/FeatureDefinition.xsd">
    <Identifier>DeviceIdentity</Identifier>
    <DisplayName>Device Identity</DisplayName>
    <Description>Which instrument the server drives and where: the device's own identification, its model, its id in the lab layout and its port.</Description>
    <Property>
        <Identifier>Identity</Identifier>
        <DisplayName>Identity</DisplayName>
        <Description>What the device reports as its name, version or serial number.</Description>
        <Observable>No</Observable>
        <DataType><Basic>String</Basic></DataType>
        <DefinedExecutionErrors><Identifier>DeviceNotAnswering</Identifier></DefinedExecutionErrors>
    </Property>
    <Property>
        <Identifier>Model</Identifier>
        <DisplayName>Model</DisplayName>
        <Description>The device model (ika_ret_control_visc, sartorius_entris).</Description>
        <Observable>No</Observable>
        <DataType><Basic>String</Basic></DataType>
    </Property>
    <Property>
        <Identifier>DeviceId</Identifier>
        <DisplayName>Device Id</DisplayName>
        <Description>The device's id in the lab layout.</Description>
        <Observable>No</Observable>
        <DataType><Basic>String</Basic></DataType>
    </Property>
    <Property>
        <Identifier>Port</Identifier>
        <DisplayName>Port</DisplayName>
        <Description>The serial port the server drives the device on.</Description>
        <Observable>No</Observable>
        <DataType><Basic>String</Basic></DataType>
    </Property>
    <DefinedExecutionError>
        <Identifier>DeviceNotAnswering</Identifier>
        <DisplayName>Device Not Answering</DisplayName>
        <Description>The instrument did not answer over its serial link (cable pulled, device off, garbled or missing replies); the message names the device and its port. The server keeps serving: the next command tries the link again.</Description>
    </DefinedExecutionError>
</Feature>
