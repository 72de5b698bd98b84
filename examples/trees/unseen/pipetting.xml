<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Fill eight wells of the plate with buffer and seal it">
      <Selector name="TakeNewTip_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="TakeNewTip" name="attach a fresh tip to the pipette"/>
            <Condition ID="IsTipOn"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: TakeNewTip"/>
      </Selector>
      <Action ID="SetPipetteVolume" name="set the pipette&apos;s volume dial" volume_ul="50"/>
      <Repeat name="FillWellWithBuffer x8" num_cycles="8">
        <Selector name="FillWellWithBuffer_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="FillWellWithBuffer" name="draw buffer into the pipette and dispense it into the next well"/>
              <Condition ID="IsWellFilled"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: FillWellWithBuffer"/>
        </Selector>
      </Repeat>
      <Action ID="EjectTip" name="eject the used tip into the waste bin"/>
      <Selector name="SealPlate_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SealPlate" name="seal the plate with adhesive film"/>
            <Condition ID="IsPlateSealed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SealPlate"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="TakeNewTip"/>
    <Condition ID="IsTipOn"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="SetPipetteVolume"><input_port name="volume_ul"/></Action>
    <Action ID="FillWellWithBuffer"/>
    <Condition ID="IsWellFilled"/>
    <Action ID="EjectTip"/>
    <Action ID="SealPlate"/>
    <Condition ID="IsPlateSealed"/>
  </TreeNodesModel>
</root>
