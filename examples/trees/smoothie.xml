<?xml version="1.0" encoding="UTF-8"?>
<!-- The smoothie task of the paper's Experiment 2: 2 strawberries, 2 bananas,
     1 kiwi, close the lid, switch on, wait, switch off. Repeat realises the
     quantities, a Condition verifies every Action, RetryUntilSuccessful gives three
     attempts, and the Selector falls back to InformStaffProblem. -->
<root BTCPP_format="4" main_tree_to_execute="MakeSmoothie">
  <BehaviorTree ID="MakeSmoothie">
    <Sequence name="make_smoothie">
      <Repeat name="add_strawberries" num_cycles="2">
        <Selector name="strawberry_or_staff">
          <Sequence>
            <Condition ID="IsStrawberryAvailable" name="strawberry available"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneStrawberryInBlender" name="put one strawberry in the blender"/>
                <Condition ID="IsStrawberryInBlender" name="strawberry in the blender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: strawberry"/>
        </Selector>
      </Repeat>
      <Repeat name="add_bananas" num_cycles="2">
        <Selector name="banana_or_staff">
          <Sequence>
            <Condition ID="IsBananaAvailable" name="banana available"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneBananaInBlender" name="put one banana in the blender"/>
                <Condition ID="IsBananaInBlender" name="banana in the blender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: banana"/>
        </Selector>
      </Repeat>
      <Repeat name="add_kiwis" num_cycles="1">
        <Selector name="kiwi_or_staff">
          <Sequence>
            <Condition ID="IsKiwiAvailable" name="kiwi available"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneKiwiInBlender" name="put one kiwi in the blender"/>
                <Condition ID="IsKiwiInBlender" name="kiwi in the blender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: kiwi"/>
        </Selector>
      </Repeat>
      <Selector name="close_lid_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseBlenderLid" name="close lid"/>
            <Condition ID="IsBlenderLidClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: close lid"/>
      </Selector>
      <Selector name="switch_on_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchBlenderOn" name="switch on"/>
            <Condition ID="IsBlenderOn"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: switch on"/>
      </Selector>
      <Delay name="blend" delay_msec="10000">
        <AlwaysSuccess name="blending"/>
      </Delay>
      <Selector name="switch_off_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchBlenderOff" name="switch off"/>
            <Condition ID="IsBlenderOff"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: switch off"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Condition ID="IsStrawberryAvailable"/>
    <Condition ID="IsStrawberryInBlender"/>
    <Condition ID="IsBananaAvailable"/>
    <Condition ID="IsBananaInBlender"/>
    <Condition ID="IsKiwiAvailable"/>
    <Condition ID="IsKiwiInBlender"/>
    <Condition ID="IsBlenderLidClosed"/>
    <Condition ID="IsBlenderOn"/>
    <Condition ID="IsBlenderOff"/>
    <Action ID="PutOneStrawberryInBlender"/>
    <Action ID="PutOneBananaInBlender"/>
    <Action ID="PutOneKiwiInBlender"/>
    <Action ID="CloseBlenderLid"/>
    <Action ID="SwitchBlenderOn"/>
    <Action ID="SwitchBlenderOff"/>
    <Action ID="InformStaffProblem"/>
  </TreeNodesModel>
</root>
