<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Make a smoothie">
      <Repeat name="PutOneStrawberryInBlender x2" num_cycles="2">
        <Fallback name="PutOneStrawberryInBlender_or_staff">
          <Sequence>
            <Condition ID="IsStrawberryAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneStrawberryInBlender" name="pick one strawberry and drop it into the blender jar"/>
                <Condition ID="IsStrawberryInBlender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: PutOneStrawberryInBlender"/>
        </Fallback>
      </Repeat>
      <Repeat name="PutOneBananaInBlender x2" num_cycles="2">
        <Fallback name="PutOneBananaInBlender_or_staff">
          <Sequence>
            <Condition ID="IsBananaAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneBananaInBlender" name="pick one banana piece and drop it into the blender jar"/>
                <Condition ID="IsBananaInBlender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: PutOneBananaInBlender"/>
        </Fallback>
      </Repeat>
      <Repeat name="PutOneKiwiInBlender x1" num_cycles="1">
        <Fallback name="PutOneKiwiInBlender_or_staff">
          <Sequence>
            <Condition ID="IsKiwiAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneKiwiInBlender" name="pick one kiwi piece and drop it into the blender jar"/>
                <Condition ID="IsKiwiInBlender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: PutOneKiwiInBlender"/>
        </Fallback>
      </Repeat>
      <Fallback name="CloseBlenderLid_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseBlenderLid" name="put the lid on the blender jar"/>
            <Condition ID="IsBlenderLidClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseBlenderLid"/>
      </Fallback>
      <Fallback name="SwitchBlenderOn_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchBlenderOn" name="start the blender" speed="high"/>
            <Condition ID="IsBlenderOn" speed="high"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SwitchBlenderOn"/>
      </Fallback>
      <Delay name="wait 10 s" delay_msec="10000">
        <AlwaysSuccess/>
      </Delay>
      <Fallback name="SwitchBlenderOff_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchBlenderOff" name="stop the blender"/>
            <Condition ID="IsBlenderOff"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SwitchBlenderOff"/>
      </Fallback>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="PutOneStrawberryInBlender"/>
    <Condition ID="IsStrawberryAvailable"/>
    <Condition ID="IsStrawberryInBlender"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="PutOneBananaInBlender"/>
    <Condition ID="IsBananaAvailable"/>
    <Condition ID="IsBananaInBlender"/>
    <Action ID="PutOneKiwiInBlender"/>
    <Condition ID="IsKiwiAvailable"/>
    <Condition ID="IsKiwiInBlender"/>
    <Action ID="CloseBlenderLid"/>
    <Condition ID="IsBlenderLidClosed"/>
    <Action ID="SwitchBlenderOn">
      <input_port name="speed"/>
    </Action>
    <Condition ID="IsBlenderOn">
      <input_port name="speed"/>
    </Condition>
    <Action ID="SwitchBlenderOff"/>
    <Condition ID="IsBlenderOff"/>
  </TreeNodesModel>
</root>
