<?xml version="1.0" encoding="UTF-8"?>
<!-- gym-aloha's AlohaInsertion-v0 as a tree: the scripted policy lifts the
     peg and the socket and pushes one into the other; the state checker holds
     the task's own success (the reward reached 4: the peg touches the pin).
     examples/sessions/insertion.toml. -->
<root BTCPP_format="4" main_tree_to_execute="Insertion">
  <BehaviorTree ID="Insertion">
    <Sequence>
      <Action ID="InsertPeg" name="insert the peg into the socket"/>
      <Condition ID="IsPegInserted" name="the peg meets the pin"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="InsertPeg"/>
    <Condition ID="IsPegInserted"/>
  </TreeNodesModel>
</root>
