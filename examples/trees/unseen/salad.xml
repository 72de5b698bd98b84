<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Prepare a salad">
      <Selector name="WashLettuce_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="WashLettuce" name="rinse the lettuce under the tap"/>
            <Condition ID="IsLettuceClean"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: WashLettuce"/>
      </Selector>
      <Selector name="TearLettuceIntoBowl_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="TearLettuceIntoBowl" name="tear the lettuce into the salad bowl"/>
            <Condition ID="IsLettuceInBowl"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: TearLettuceIntoBowl"/>
      </Selector>
      <Repeat name="AddCucumberSlice x6" num_cycles="6">
        <Selector name="AddCucumberSlice_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="AddCucumberSlice" name="put one slice of cucumber into the bowl"/>
              <Condition ID="IsCucumberInBowl"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: AddCucumberSlice"/>
        </Selector>
      </Repeat>
      <Repeat name="AddCherryTomato x4" num_cycles="4">
        <Selector name="AddCherryTomato_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="AddCherryTomato" name="put one cherry tomato into the bowl"/>
              <Condition ID="IsTomatoInBowl"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: AddCherryTomato"/>
        </Selector>
      </Repeat>
      <Selector name="PourDressing_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourDressing" name="pour the dressing over the salad"/>
            <Condition ID="IsSaladDressed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PourDressing"/>
      </Selector>
      <Action ID="TossSalad" name="toss the salad with two spoons"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="WashLettuce"/>
    <Condition ID="IsLettuceClean"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="TearLettuceIntoBowl"/>
    <Condition ID="IsLettuceInBowl"/>
    <Action ID="AddCucumberSlice"/>
    <Condition ID="IsCucumberInBowl"/>
    <Action ID="AddCherryTomato"/>
    <Condition ID="IsTomatoInBowl"/>
    <Action ID="PourDressing"/>
    <Condition ID="IsSaladDressed"/>
    <Action ID="TossSalad"/>
  </TreeNodesModel>
</root>
