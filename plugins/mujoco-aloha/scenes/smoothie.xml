<!-- The smoothie tabletop of the paper's Experiment 2 on gym-aloha's bimanual
     ViperX rig: the rig (scene.xml, the two vx300s arms and their actuators,
     as gym-aloha 0.1.5's bimanual_viperx_transfer_cube.xml has them,
     Apache-2.0) with a blender (a jar on a base, a lid, a slide switch) and
     small rigid pieces standing for the fruit. mujoco-aloha loads it from
     gym-aloha's assets folder, where the includes are, and puts the pieces in
     at the marker below, as many of each fruit as the robot's config asks,
     each a body of its fruit's class. -->
<mujoco model="aloha smoothie tabletop">
    <include file="scene.xml"/>
    <include file="vx300s_dependencies.xml"/>
    <!-- The rig's inertias come from its <inertial> elements; the blender's,
         the lid's and the pieces' from their geoms (any group). -->
    <compiler inertiagrouprange="0 5"/>
    <!-- Bodies at rest sleep (MuJoCo 3.8): the pieces on the counter cost
         nothing until something touches them, which wakes them. -->
    <option>
        <flag sleep="enable"/>
    </option>

    <default>
        <!-- The pieces: a cut piece of fruit is small, light and firm. -->
        <default class="piece">
            <geom condim="4" solimp="2 1 0.01" solref="0.01 1" friction="1 0.005 0.0001" density="600"/>
            <default class="strawberry">
                <geom type="box" size="0.014 0.014 0.014" rgba="0.85 0.1 0.15 1"/>
            </default>
            <default class="banana">
                <geom type="cylinder" size="0.016 0.015" rgba="0.98 0.9 0.55 1"/>
            </default>
            <default class="kiwi">
                <geom type="cylinder" size="0.019 0.013" rgba="0.45 0.7 0.2 1"/>
            </default>
        </default>
        <default class="blender">
            <geom type="box" condim="4" friction="1 0.005 0.0001" rgba="0.75 0.85 0.95 0.35"/>
        </default>
    </default>

    <worldbody>
        <include file="vx300s_left.xml"/>
        <include file="vx300s_right.xml"/>

        <!-- The floor under the table, where a dropped piece ends up. -->
        <geom name="floor" type="plane" pos="0 0.6 -0.75" size="3 3 0.1" rgba="0.35 0.3 0.25 1"/>

        <!-- The blender: a base on the table, the jar on it (inner 10.2 x 10.2 cm,
             8.6 cm deep, open at the top), fixed; the switch beside the base. -->
        <body name="blender" pos="0 0.56 0">
            <geom name="blender_base" class="blender" size="0.075 0.075 0.015" pos="0 0 0.015" rgba="0.2 0.2 0.25 1"/>
            <geom name="jar_floor" class="blender" size="0.059 0.059 0.01" pos="0 0 0.024"/>
            <geom name="jar_wall_front" class="blender" size="0.059 0.004 0.045" pos="0 -0.055 0.075"/>
            <geom name="jar_wall_back" class="blender" size="0.059 0.004 0.045" pos="0 0.055 0.075"/>
            <geom name="jar_wall_left" class="blender" size="0.004 0.051 0.045" pos="-0.055 0 0.075"/>
            <geom name="jar_wall_right" class="blender" size="0.004 0.051 0.045" pos="0.055 0 0.075"/>
            <!-- The jar's inner volume, for the checker: a site, not a geom. -->
            <site name="jar_inside" type="box" size="0.051 0.051 0.045" pos="0 0 0.079" rgba="0 0 0 0"/>
            <site name="lid_seat" type="sphere" size="0.005" pos="0 0 0.125" rgba="0 0 0 0"/>
            <!-- The switch: a knob on a housing to the right of the base that
                 slides 4 cm along +y; back (+y) is on, front is off. It stands
                 clear of the lid's overhang, so that pushing it does not touch the lid. -->
            <geom name="switch_housing" class="blender" size="0.02 0.035 0.012" pos="0.14 -0.02 0.012" rgba="0.2 0.2 0.25 1"/>
            <body name="switch" pos="0.14 -0.04 0.024">
                <joint name="switch" type="slide" axis="0 1 0" range="0 0.04" limited="true" frictionloss="0.8" damping="2" armature="0.01"/>
                <geom name="switch_knob" type="box" size="0.012 0.008 0.016" pos="0 0 0.016" mass="0.02" condim="4" friction="1 0.005 0.0001" rgba="0.9 0.2 0.1 1"/>
            </body>
        </body>

        <!-- The lid: a plate that covers the jar's rim, with a knob to grasp,
             on the table beside the blender. -->
        <body name="lid" pos="-0.19 0.7 0.005">
            <freejoint name="lid"/>
            <geom name="lid_plate" type="box" size="0.066 0.066 0.005" mass="0.03" condim="4" friction="1 0.005 0.0001" rgba="0.75 0.85 0.95 0.8"/>
            <geom name="lid_knob" type="box" size="0.011 0.011 0.02" pos="0 0 0.025" mass="0.01" condim="4" solimp="2 1 0.01" solref="0.01 1" friction="1 0.005 0.0001" rgba="0.2 0.2 0.25 1"/>
        </body>

        <!-- pieces -->
    </worldbody>

    <actuator>
        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_left/waist" kp="800"  user="1" forcelimited="true" forcerange="-150 150"/>
        <position ctrllimited="true" ctrlrange="-1.85005 1.25664" joint="vx300s_left/shoulder" kp="1600"  user="1" forcelimited="true" forcerange="-300 300"/>
        <position ctrllimited="true" ctrlrange="-1.76278 1.6057" joint="vx300s_left/elbow" kp="800"  user="1" forcelimited="true" forcerange="-100 100"/>
        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_left/forearm_roll" kp="10"  user="1" forcelimited="true" forcerange="-100 100"/>
        <position ctrllimited="true" ctrlrange="-1.8675 2.23402" joint="vx300s_left/wrist_angle" kp="50"  user="1"/>
        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_left/wrist_rotate" kp="20"  user="1"/>
        <position ctrllimited="true" ctrlrange="0.021 0.057" joint="vx300s_left/left_finger" kp="200"  user="1"/>
        <position ctrllimited="true" ctrlrange="-0.057 -0.021" joint="vx300s_left/right_finger" kp="200"  user="1"/>

        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_right/waist" kp="800"  user="1" forcelimited="true" forcerange="-150 150"/>
        <position ctrllimited="true" ctrlrange="-1.85005 1.25664" joint="vx300s_right/shoulder" kp="1600"  user="1" forcelimited="true" forcerange="-300 300"/>
        <position ctrllimited="true" ctrlrange="-1.76278 1.6057" joint="vx300s_right/elbow" kp="800"  user="1" forcelimited="true" forcerange="-100 100"/>
        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_right/forearm_roll" kp="10"  user="1" forcelimited="true" forcerange="-100 100"/>
        <position ctrllimited="true" ctrlrange="-1.8675 2.23402" joint="vx300s_right/wrist_angle" kp="50"  user="1"/>
        <position ctrllimited="true" ctrlrange="-3.14158 3.14158" joint="vx300s_right/wrist_rotate" kp="20"  user="1"/>
        <position ctrllimited="true" ctrlrange="0.021 0.057" joint="vx300s_right/left_finger" kp="200"  user="1"/>
        <position ctrllimited="true" ctrlrange="-0.057 -0.021" joint="vx300s_right/right_finger" kp="200"  user="1"/>
    </actuator>
</mujoco>
