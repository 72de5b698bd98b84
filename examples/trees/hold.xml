<?xml version="1.0" encoding="UTF-8"?>
<!-- The smallest tree a robot runs: hold the start pose for a second (a
     policy that sends the first observed joints back), then check with the
     top camera that the scene changed (on gym-aloha's rig the cube, placed
     3 cm above the table, drops onto it, and the arms settle under gravity).
     examples/sessions/mujoco-aloha.toml. -->
<root BTCPP_format="4" main_tree_to_execute="Hold">
  <BehaviorTree ID="Hold">
    <Sequence>
      <Action ID="HoldStill" name="hold the start pose"/>
      <Condition ID="SceneChanged" name="the scene settled"/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="HoldStill"/>
    <Condition ID="SceneChanged"/>
  </TreeNodesModel>
</root>
