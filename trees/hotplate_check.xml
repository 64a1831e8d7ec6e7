<?xml version="1.0" encoding="UTF-8"?>
<!-- The hotplate's stir and heat check: the dish's bar spins up at 300 rpm, then the plate
     heats to 40 °C (regulated on its own plate sensor: the dish is empty) and holds it a
     minute (the heater goes off after the hold).
     Run it: chembt run trees/hotplate_check.xml -->
<root BTCPP_format="4" main_tree_to_execute="hotplate_check">
  <BehaviorTree ID="hotplate_check">
    <Sequence name="hotplate check">
      <stir name="stir at 300 rpm" vessel="dish" speed_rpm="300 rpm" duration_s="30 s"/>
      <Timeout name="heat-up within 30 min" msec="1800000">
        <heat name="heat the plate to 40 °C and hold" vessel="dish" temperature_c="40 °C" sensor="plate" duration_s="1 min"/>
      </Timeout>
    </Sequence>
  </BehaviorTree>
</root>
