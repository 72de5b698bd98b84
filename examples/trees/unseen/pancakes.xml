<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Make three pancakes">
      <Repeat name="CrackEggIntoBowl x2" num_cycles="2">
        <Selector name="CrackEggIntoBowl_or_staff">
          <Sequence>
            <Condition ID="IsEggAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="CrackEggIntoBowl" name="crack one egg into the mixing bowl"/>
                <Condition ID="IsEggInBowl"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: CrackEggIntoBowl"/>
        </Selector>
      </Repeat>
      <Selector name="AddFlour_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="AddFlour" name="pour the flour into the bowl"/>
            <Condition ID="IsFlourInBowl"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: AddFlour"/>
      </Selector>
      <Selector name="WhiskBatter_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="WhiskBatter" name="whisk the bowl into a smooth batter"/>
            <Condition ID="IsBatterSmooth"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: WhiskBatter"/>
      </Selector>
      <Selector name="HeatPan_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="HeatPan" name="put the pan on the hot stove"/>
            <Condition ID="IsPanHot"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: HeatPan"/>
      </Selector>
      <Delay name="wait 60 s" delay_msec="60000">
        <AlwaysSuccess/>
      </Delay>
      <Repeat name="CookPancake x3" num_cycles="3">
        <Selector name="CookPancake_or_staff">
          <Sequence>
            <Condition ID="IsPanHot"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="CookPancake" name="pour one ladle of batter into the pan and cook one pancake"/>
                <Condition ID="IsPancakeOnPlate"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: CookPancake"/>
        </Selector>
      </Repeat>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="CrackEggIntoBowl"/>
    <Condition ID="IsEggAvailable"/>
    <Condition ID="IsEggInBowl"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="AddFlour"/>
    <Condition ID="IsFlourInBowl"/>
    <Action ID="WhiskBatter"/>
    <Condition ID="IsBatterSmooth"/>
    <Action ID="HeatPan"/>
    <Condition ID="IsPanHot"/>
    <Action ID="CookPancake"/>
    <Condition ID="IsPancakeOnPlate"/>
  </TreeNodesModel>
</root>
