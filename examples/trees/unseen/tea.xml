<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Make a cup of tea with two sugars">
      <Selector name="FillKettle_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="FillKettle" name="fill the kettle with water"/>
            <Condition ID="IsKettleFull"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: FillKettle"/>
      </Selector>
      <Selector name="SwitchKettleOn_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchKettleOn" name="switch the kettle on to boil the water"/>
            <Condition ID="IsKettleOn"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SwitchKettleOn"/>
      </Selector>
      <Delay name="wait 120 s" delay_msec="120000">
        <AlwaysSuccess/>
      </Delay>
      <Selector name="PutTeaBagInCup_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutTeaBagInCup" name="put one tea bag into the cup"/>
            <Condition ID="IsTeaBagInCup"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutTeaBagInCup"/>
      </Selector>
      <Selector name="PourWaterIntoCup_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourWaterIntoCup" name="pour the hot water from the kettle into the cup"/>
            <Condition ID="IsCupFilled"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PourWaterIntoCup"/>
      </Selector>
      <Repeat name="AddSugarCube x2" num_cycles="2">
        <Selector name="AddSugarCube_or_staff">
          <Sequence>
            <Condition ID="IsSugarAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="AddSugarCube" name="drop one sugar cube into the cup"/>
                <Condition ID="IsSugarInCup"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: AddSugarCube"/>
        </Selector>
      </Repeat>
      <Action ID="StirCup" name="stir the cup with a spoon"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="FillKettle"/>
    <Condition ID="IsKettleFull"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="SwitchKettleOn"/>
    <Condition ID="IsKettleOn"/>
    <Action ID="PutTeaBagInCup"/>
    <Condition ID="IsTeaBagInCup"/>
    <Action ID="PourWaterIntoCup"/>
    <Condition ID="IsCupFilled"/>
    <Action ID="AddSugarCube"/>
    <Condition ID="IsSugarAvailable"/>
    <Condition ID="IsSugarInCup"/>
    <Action ID="StirCup"/>
  </TreeNodesModel>
</root>
