<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4">
  <BehaviorTree ID="MakeMargarita">
    <Sequence name="make_margarita">
      <Condition ID="IsGlassOnTable"/>
      <Selector name="add_ice_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="AddIceToShaker" name="add ice"/>
            <Condition ID="IsIceInShaker"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Selector name="pour_tequila_or_staff">
        <RetryUntilSuccessful num_attempts="2">
          <Sequence>
            <Action ID="PourTequila" name="pour tequila"/>
            <Condition ID="IsTequilaInShaker"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Selector name="pour_lime_juice_or_staff">
        <RetryUntilSuccessful num_attempts="2">
          <Sequence>
            <Action ID="PourLimeJuice" name="pour lime juice"/>
            <Condition ID="IsLimeJuiceInShaker"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Selector name="pour_orange_liqueur_or_staff">
        <RetryUntilSuccessful num_attempts="2">
          <Sequence>
            <Action ID="PourOrangeLiqueur" name="pour orange liqueur"/>
            <Condition ID="IsOrangeLiqueurInShaker"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Selector name="close_shaker_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseShaker" name="close shaker"/>
            <Condition ID="IsShakerClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Repeat name="shake" num_cycles="12">
        <Action ID="ShakeShaker"/>
      </Repeat>
      <Selector name="serve_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourShakerIntoGlass" name="serve"/>
            <Condition ID="IsGlassFilled"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem"/>
      </Selector>
      <Action ID="ServeGlass"/>
    </Sequence>
  </BehaviorTree>
</root>
