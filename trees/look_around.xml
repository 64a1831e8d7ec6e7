<?xml version="1.0" encoding="UTF-8"?>
<!-- The look-around alone: the hand's camera finds every tagged vessel of the bench (three
     sightings of each AprilTag), the poses seen go into the scene belief and the planner's
     collision world, and the arm goes back to where it started. The run record's
     look_around event says what was seen where and what was not seen.
     Run it: chembt run trees/look_around.xml -->
<root BTCPP_format="4" main_tree_to_execute="look_around">
  <BehaviorTree ID="look_around">
    <Sequence name="look around the bench">
      <look_around name="find every tagged vessel" min_views="3" max_s="5 min"/>
    </Sequence>
  </BehaviorTree>
</root>
