<?xml version="1.0" encoding="UTF-8"?>
<!-- The cocktail task of the paper's Experiment 1 after the dialogue settled on a
     Margarita: measure and pour tequila, lime juice and orange liqueur into the
     shaker, shake, pour into the glass, serve. Each pour is a SubTree with its
     bottle remapped, so the same verified-retry idiom serves every ingredient. -->
<root BTCPP_format="4" main_tree_to_execute="MakeMargarita">
  <BehaviorTree ID="MakeMargarita">
    <Sequence name="make_margarita">
      <Selector name="glass_ready_or_staff">
        <Condition ID="IsGlassOnTable" name="glass on the table"/>
        <Action ID="InformStaffProblem" name="ask staff: no glass"/>
      </Selector>
      <SubTree ID="PourIngredient" name="pour_tequila" bottle="tequila" amount_ml="45"/>
      <SubTree ID="PourIngredient" name="pour_lime_juice" bottle="lime_juice" amount_ml="30"/>
      <SubTree ID="PourIngredient" name="pour_orange_liqueur" bottle="orange_liqueur" amount_ml="15"/>
      <Selector name="shake_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="CloseShaker" name="close the shaker"/>
            <Condition ID="IsShakerClosed"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: shaker lid"/>
      </Selector>
      <Repeat name="shake" num_cycles="10">
        <Action ID="ShakeShaker" name="shake once"/>
      </Repeat>
      <Selector name="serve_or_staff">
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourShakerIntoGlass" name="pour into the glass"/>
            <Condition ID="IsGlassFilled"/>
          </Sequence>
        </RetryUntilSuccessful>
        <Action ID="InformStaffProblem" name="ask staff: serving"/>
      </Selector>
      <Action ID="ServeGlass" name="serve"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="PourIngredient">
    <Selector name="pour_or_staff">
      <Sequence>
        <Condition ID="IsBottleAvailable" bottle="{bottle}"/>
        <RetryUntilSuccessful num_attempts="3">
          <Sequence>
            <Action ID="PourFromBottle" bottle="{bottle}" amount_ml="{amount_ml}"/>
            <Condition ID="IsIngredientInShaker" bottle="{bottle}"/>
          </Sequence>
        </RetryUntilSuccessful>
      </Sequence>
      <Action ID="InformStaffProblem" name="ask staff: pouring"/>
    </Selector>
  </BehaviorTree>
  <TreeNodesModel>
    <SubTree ID="PourIngredient">
      <input_port name="bottle">which bottle to pour from</input_port>
      <input_port name="amount_ml">how much, in millilitres</input_port>
    </SubTree>
    <Condition ID="IsGlassOnTable"/>
    <Condition ID="IsBottleAvailable"><input_port name="bottle"/></Condition>
    <Condition ID="IsIngredientInShaker"><input_port name="bottle"/></Condition>
    <Condition ID="IsShakerClosed"/>
    <Condition ID="IsGlassFilled"/>
    <Action ID="PourFromBottle"><input_port name="bottle"/><input_port name="amount_ml" type="unsigned int"/></Action>
    <Action ID="CloseShaker"/>
    <Action ID="ShakeShaker"/>
    <Action ID="PourShakerIntoGlass"/>
    <Action ID="ServeGlass"/>
    <Action ID="InformStaffProblem"/>
  </TreeNodesModel>
</root>
