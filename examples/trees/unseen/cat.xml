<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Feed the cat">
      <Selector name="OpenCatFoodTin_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenCatFoodTin" name="open a tin of cat food"/>
            <Condition ID="IsTinOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenCatFoodTin"/>
      </Selector>
      <Repeat name="SpoonFoodIntoBowl x3" num_cycles="3">
        <Selector name="SpoonFoodIntoBowl_or_staff">
          <Sequence>
            <Condition ID="IsTinOpen"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="SpoonFoodIntoBowl" name="spoon one spoonful of cat food into the cat&apos;s bowl"/>
                <Condition ID="IsFoodInBowl"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: SpoonFoodIntoBowl"/>
        </Selector>
      </Repeat>
      <Selector name="FillWaterBowl_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="FillWaterBowl" name="fill the cat&apos;s water bowl at the tap"/>
            <Condition ID="IsWaterBowlFull"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: FillWaterBowl"/>
      </Selector>
      <Selector name="PutBowlsOnFloor_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutBowlsOnFloor" name="put the cat&apos;s bowls down on the kitchen floor"/>
            <Condition ID="AreBowlsOnFloor"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutBowlsOnFloor"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenCatFoodTin"/>
    <Condition ID="IsTinOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="SpoonFoodIntoBowl"/>
    <Condition ID="IsFoodInBowl"/>
    <Action ID="FillWaterBowl"/>
    <Condition ID="IsWaterBowlFull"/>
    <Action ID="PutBowlsOnFloor"/>
    <Condition ID="AreBowlsOnFloor"/>
  </TreeNodesModel>
</root>
