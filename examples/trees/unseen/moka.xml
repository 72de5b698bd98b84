<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Make a black coffee with the moka pot">
      <Selector name="FillMokaBoiler_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="FillMokaBoiler" name="fill the moka pot&apos;s boiler with water up to the valve"/>
            <Condition ID="IsBoilerFilled"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: FillMokaBoiler"/>
      </Selector>
      <Selector name="FillCoffeeBasket_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="FillCoffeeBasket" name="fill the moka pot&apos;s filter basket with ground coffee"/>
            <Condition ID="IsBasketFull"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: FillCoffeeBasket"/>
      </Selector>
      <Selector name="ScrewMokaTop_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="ScrewMokaTop" name="screw the moka pot&apos;s top onto its boiler"/>
            <Condition ID="IsPotClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: ScrewMokaTop"/>
      </Selector>
      <Selector name="PlaceMokaOnStove_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PlaceMokaOnStove" name="put the moka pot on the stove"/>
            <Condition ID="IsPotOnStove"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PlaceMokaOnStove"/>
      </Selector>
      <Selector name="SwitchStoveOn_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchStoveOn" name="switch the stove on under the moka pot"/>
            <Condition ID="IsStoveOn"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SwitchStoveOn"/>
      </Selector>
      <Delay name="wait 300 s" delay_msec="300000">
        <AlwaysSuccess/>
      </Delay>
      <Selector name="SwitchStoveOff_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="SwitchStoveOff" name="switch the stove off"/>
            <Condition ID="IsStoveOff"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: SwitchStoveOff"/>
      </Selector>
      <Selector name="PourCoffeeIntoCup_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourCoffeeIntoCup" name="pour the coffee from the moka pot into the cup"/>
            <Condition ID="IsCupFilled"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PourCoffeeIntoCup"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="FillMokaBoiler"/>
    <Condition ID="IsBoilerFilled"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="FillCoffeeBasket"/>
    <Condition ID="IsBasketFull"/>
    <Action ID="ScrewMokaTop"/>
    <Condition ID="IsPotClosed"/>
    <Action ID="PlaceMokaOnStove"/>
    <Condition ID="IsPotOnStove"/>
    <Action ID="SwitchStoveOn"/>
    <Condition ID="IsStoveOn"/>
    <Action ID="SwitchStoveOff"/>
    <Condition ID="IsStoveOff"/>
    <Action ID="PourCoffeeIntoCup"/>
    <Condition ID="IsCupFilled"/>
  </TreeNodesModel>
</root>
