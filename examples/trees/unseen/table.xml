<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Set the table for dinner">
      <Repeat name="PlacePlate x4" num_cycles="4">
        <Selector name="PlacePlate_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PlacePlate" name="put one plate on the table"/>
              <Condition ID="IsPlateOnTable"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PlacePlate"/>
        </Selector>
      </Repeat>
      <Repeat name="PlaceFork x4" num_cycles="4">
        <Selector name="PlaceFork_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PlaceFork" name="put one fork beside a plate"/>
              <Condition ID="IsForkOnTable"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PlaceFork"/>
        </Selector>
      </Repeat>
      <Repeat name="PlaceKnife x4" num_cycles="4">
        <Selector name="PlaceKnife_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PlaceKnife" name="put one knife beside a plate"/>
              <Condition ID="IsKnifeOnTable"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PlaceKnife"/>
        </Selector>
      </Repeat>
      <Repeat name="PlaceGlass x4" num_cycles="4">
        <Selector name="PlaceGlass_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PlaceGlass" name="put one glass above a plate"/>
              <Condition ID="IsGlassOnTable"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PlaceGlass"/>
        </Selector>
      </Repeat>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="PlacePlate"/>
    <Condition ID="IsPlateOnTable"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="PlaceFork"/>
    <Condition ID="IsForkOnTable"/>
    <Action ID="PlaceKnife"/>
    <Condition ID="IsKnifeOnTable"/>
    <Action ID="PlaceGlass"/>
    <Condition ID="IsGlassOnTable"/>
  </TreeNodesModel>
</root>
