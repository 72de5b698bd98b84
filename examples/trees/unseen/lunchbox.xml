<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Pack a lunch box with a sandwich and an apple">
      <Selector name="OpenLunchBox_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenLunchBox" name="open the lunch box&apos;s lid"/>
            <Condition ID="IsBoxOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenLunchBox"/>
      </Selector>
      <Selector name="PutSandwichInBox_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutSandwichInBox" name="put the wrapped sandwich into the lunch box"/>
            <Condition ID="IsSandwichInBox"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutSandwichInBox"/>
      </Selector>
      <Selector name="PutAppleInBox_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutAppleInBox" name="put an apple into the lunch box"/>
            <Condition ID="IsAppleInBox"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutAppleInBox"/>
      </Selector>
      <Selector name="CloseLunchBox_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseLunchBox" name="close the lunch box&apos;s lid"/>
            <Condition ID="IsBoxClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseLunchBox"/>
      </Selector>
      <Selector name="PutBoxInBag_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PutBoxInBag" name="put the closed lunch box into the school bag"/>
            <Condition ID="IsBoxInBag"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: PutBoxInBag"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenLunchBox"/>
    <Condition ID="IsBoxOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="PutSandwichInBox"/>
    <Condition ID="IsSandwichInBox"/>
    <Action ID="PutAppleInBox"/>
    <Condition ID="IsAppleInBox"/>
    <Action ID="CloseLunchBox"/>
    <Condition ID="IsBoxClosed"/>
    <Action ID="PutBoxInBag"/>
    <Condition ID="IsBoxInBag"/>
  </TreeNodesModel>
</root>
