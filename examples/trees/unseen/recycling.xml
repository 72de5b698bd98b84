<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="MainTree">
  <BehaviorTree ID="MainTree">
    <Sequence name="Sort the recycling into its bins">
      <Selector name="OpenRecyclingBins_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="OpenRecyclingBins" name="lift the lids of the recycling bins"/>
            <Condition ID="AreBinsOpen"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: OpenRecyclingBins"/>
      </Selector>
      <Repeat name="PutBottleInGlassBin x3" num_cycles="3">
        <Selector name="PutBottleInGlassBin_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PutBottleInGlassBin" name="put one glass bottle from the pile into the glass bin"/>
              <Condition ID="IsBottleInBin"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PutBottleInGlassBin"/>
        </Selector>
      </Repeat>
      <Repeat name="PutCanInMetalBin x2" num_cycles="2">
        <Selector name="PutCanInMetalBin_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PutCanInMetalBin" name="put one can from the pile into the metal bin"/>
              <Condition ID="IsCanInBin"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PutCanInMetalBin"/>
        </Selector>
      </Repeat>
      <Repeat name="PutPaperInPaperBin x4" num_cycles="4">
        <Selector name="PutPaperInPaperBin_or_staff">
          <RetryUntilSuccessful num_attempts="3">
            <Sequence>
              <Action ID="PutPaperInPaperBin" name="put one newspaper from the pile into the paper bin"/>
              <Condition ID="IsPaperInBin"/>
            </Sequence>
          </RetryUntilSuccessful>
          <Action ID="InformStaffProblem" name="ask staff: PutPaperInPaperBin"/>
        </Selector>
      </Repeat>
      <Selector name="CloseRecyclingBins_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseRecyclingBins" name="close the lids of the recycling bins"/>
            <Condition ID="AreBinsClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: CloseRecyclingBins"/>
      </Selector>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="OpenRecyclingBins"/>
    <Condition ID="AreBinsOpen"/>
    <Action ID="InformStaffProblem"/>
    <Action ID="PutBottleInGlassBin"/>
    <Condition ID="IsBottleInBin"/>
    <Action ID="PutCanInMetalBin"/>
    <Condition ID="IsCanInBin"/>
    <Action ID="PutPaperInPaperBin"/>
    <Condition ID="IsPaperInBin"/>
    <Action ID="CloseRecyclingBins"/>
    <Condition ID="AreBinsClosed"/>
  </TreeNodesModel>
</root>
