<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Water the plants">
      <Selector name="PickUpWateringCan_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PickUpWateringCan" name="pick up the watering can"/>
            <Condition ID="IsCanInHand"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PickUpWateringCan"/>
      </Selector>
      <Selector name="FillWateringCan_or_staff">
        <Sequence>
          <Condition ID="IsCanInHand"/>
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="FillWateringCan" name="fill the watering can at the tap"/>
              <Condition ID="IsCanFull"/>
            </Sequence>
          </RetryUntilSuccessful>
        </Sequence>
        <Action ID="InformStaffProblem" name="ask staff: FillWateringCan"/>
      </Selector>
      <Repeat name="WaterOnePlant x3" num_cycles="3">
        <Selector name="WaterOnePlant_or_staff">
          <Sequence>
            <Condition ID="IsCanFull"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="WaterOnePlant" name="water the next plant on the shelf"/>
                <Condition ID="IsPlantWatered"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: WaterOnePlant"/>
        </Selector>
      </Repeat>
      <Selector name="PutDownWateringCan_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutDownWateringCan" name="put the watering can back on its shelf"/>
            <Condition ID="IsCanOnShelf"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutDownWateringCan"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="PickUpWateringCan"/>
    <Condition ID="IsCanInHand"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="FillWateringCan"/>
    <Condition ID="IsCanFull"/>
    <Action ID="WaterOnePlant"/>
    <Condition ID="IsPlantWatered"/>
    <Action ID="PutDownWateringCan"/>
    <Condition ID="IsCanOnShelf"/>
  </TreeNodesModel>
</root>
