<?xml version="1.0" encoding="UTF-8"?>
<!-- Move the salt's beaker from where it stands to a free spot of the table, 45 cm in front
     of the robot. Nothing is planned beforehand: the look-around finds the beakers, the pick
     plans its side grasp of the beaker where the camera saw it (looked at again from close
     by just before), the place plans the carry and the descent to the spot.
     Run it: chembt run trees/move_beaker.xml -->
<root BTCPP_format="4" main_tree_to_execute="move_beaker">
  <BehaviorTree ID="move_beaker">
    <Sequence name="move the salt's beaker">
      <look_around name="find the beakers" vessels="nacl_beaker, sucrose_beaker, dish, water_beaker"/>
      <RetryUntilSuccessful name="grasp, up to 3 attempts" num_attempts="3">
        <RefineBeforeGrasp name="look again at nacl_beaker" vessel="nacl_beaker" bound_m="0.05">
          <pick name="pick nacl_beaker" vessel="nacl_beaker"/>
        </RefineBeforeGrasp>
      </RetryUntilSuccessful>
      <RetryUntilSuccessful name="set down, up to 3 attempts" num_attempts="3">
        <place name="set nacl_beaker down in front" vessel="nacl_beaker" pose="0.45; 0.05"/>
      </RetryUntilSuccessful>
    </Sequence>
  </BehaviorTree>
</root>
