<?xml version="1.0" encoding="UTF-8"?>
<!-- gym-aloha's AlohaTransferCube-v0 as a tree: the scripted policy hands the
     cube from the right gripper to the left; the state checker holds the
     task's own success (the reward reached 4: the left gripper holds the cube
     off the table). examples/sessions/transfer-cube.toml. -->
<root BTCPP_format="4" main_tree_to_execute="TransferCube">
  <BehaviorTree ID="TransferCube">
    <Sequence>
      <Action ID="TransferCube" name="hand the cube over"/>
      <Condition ID="IsCubeTransferred" name="the left gripper holds it"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="TransferCube"/>
    <Condition ID="IsCubeTransferred"/>
  </TreeNodesModel>
</root>
