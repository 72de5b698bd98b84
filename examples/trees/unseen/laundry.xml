<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Do the laundry">
      <Selector name="OpenWasherDoor_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenWasherDoor" name="open the washing machine&apos;s door"/>
            <Condition ID="IsDoorOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenWasherDoor"/>
      </Selector>
      <Repeat name="LoadArmfulOfClothes x2" num_cycles="2">
        <Selector name="LoadArmfulOfClothes_or_staff">
          <Sequence>
            <Condition ID="IsBasketNotEmpty"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="LoadArmfulOfClothes" name="put one armful of clothes from the basket into the drum"/>
                <Condition ID="IsClothesInDrum"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: LoadArmfulOfClothes"/>
        </Selector>
      </Repeat>
      <Selector name="CloseWasherDoor_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseWasherDoor" name="close the washing machine&apos;s door"/>
            <Condition ID="IsDoorClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseWasherDoor"/>
      </Selector>
      <Selector name="AddDetergent_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="AddDetergent" name="pour detergent into the drawer"/>
            <Condition ID="IsDetergentAdded"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: AddDetergent"/>
      </Selector>
      <Selector name="StartWasher_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="StartWasher" name="start the washing machine" program="cotton"/>
            <Condition ID="IsWasherRunning" program="cotton"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: StartWasher"/>
      </Selector>
      <Delay name="wait 900 s" delay_msec="900000">
        <AlwaysSuccess/>
      </Delay>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenWasherDoor"/>
    <Condition ID="IsDoorOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="LoadArmfulOfClothes"/>
    <Condition ID="IsBasketNotEmpty"/>
    <Condition ID="IsClothesInDrum"/>
    <Action ID="CloseWasherDoor"/>
    <Condition ID="IsDoorClosed"/>
    <Action ID="AddDetergent"/>
    <Condition ID="IsDetergentAdded"/>
    <Action ID="StartWasher"><input_port name="program"/></Action>
    <Condition ID="IsWasherRunning"><input_port name="program"/></Condition>
  </TreeNodesModel>
</root>
