<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Load the dishwasher and start it">
      <Selector name="OpenDishwasher_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenDishwasher" name="open the dishwasher&apos;s door and pull out the racks"/>
            <Condition ID="IsDishwasherOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenDishwasher"/>
      </Selector>
      <Repeat name="LoadPlate x6" num_cycles="6">
        <Selector name="LoadPlate_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="LoadPlate" name="put one dirty plate into the lower rack"/>
              <Condition ID="IsPlateInRack"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: LoadPlate"/>
        </Selector>
      </Repeat>
      <Repeat name="LoadGlass x4" num_cycles="4">
        <Selector name="LoadGlass_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="LoadGlass" name="put one dirty glass into the upper rack"/>
              <Condition ID="IsGlassInRack"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: LoadGlass"/>
        </Selector>
      </Repeat>
      <Selector name="AddDishwasherTablet_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="AddDishwasherTablet" name="put a tablet into the dishwasher&apos;s detergent drawer"/>
            <Condition ID="IsTabletIn"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: AddDishwasherTablet"/>
      </Selector>
      <Selector name="CloseDishwasher_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseDishwasher" name="push the racks in and close the dishwasher&apos;s door"/>
            <Condition ID="IsDishwasherClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseDishwasher"/>
      </Selector>
      <Selector name="StartDishwasher_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="StartDishwasher" name="start the dishwasher" program="eco"/>
            <Condition ID="IsDishwasherRunning" program="eco"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: StartDishwasher"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenDishwasher"/>
    <Condition ID="IsDishwasherOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="LoadPlate"/>
    <Condition ID="IsPlateInRack"/>
    <Action ID="LoadGlass"/>
    <Condition ID="IsGlassInRack"/>
    <Action ID="AddDishwasherTablet"/>
    <Condition ID="IsTabletIn"/>
    <Action ID="CloseDishwasher"/>
    <Condition ID="IsDishwasherClosed"/>
    <Action ID="StartDishwasher"><input_port name="program"/></Action>
    <Condition ID="IsDishwasherRunning"><input_port name="program"/></Condition>
  </TreeNodesModel>
</root>
