<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Fold the towels and put them away">
      <Selector name="OpenLinenCupboard_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenLinenCupboard" name="open the linen cupboard&apos;s door"/>
            <Condition ID="IsCupboardOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenLinenCupboard"/>
      </Selector>
      <Repeat name="FoldTowel x5" num_cycles="5">
        <Selector name="FoldTowel_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="FoldTowel" name="take one towel from the basket and fold it in three"/>
              <Condition ID="IsTowelFolded"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: FoldTowel"/>
        </Selector>
      </Repeat>
      <Selector name="StackTowelsInCupboard_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="StackTowelsInCupboard" name="put the stack of folded towels on the cupboard&apos;s shelf"/>
            <Condition ID="AreTowelsOnShelf"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: StackTowelsInCupboard"/>
      </Selector>
      <Selector name="CloseLinenCupboard_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseLinenCupboard" name="close the linen cupboard&apos;s door"/>
            <Condition ID="IsCupboardClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseLinenCupboard"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenLinenCupboard"/>
    <Condition ID="IsCupboardOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="FoldTowel"/>
    <Condition ID="IsTowelFolded"/>
    <Action ID="StackTowelsInCupboard"/>
    <Condition ID="AreTowelsOnShelf"/>
    <Action ID="CloseLinenCupboard"/>
    <Condition ID="IsCupboardClosed"/>
  </TreeNodesModel>
</root>
