"""gym-aloha itself, for the differential test of plugins/mujoco-aloha.

Reads one JSON request on stdin:

    {"task": "transfer_cube" | "insertion", "seed": S, "steps": N, "frames": [k, ...],
     "actions": [[14 floats] x N] (optional: these instead of the scripted ones)}

and prints one JSON object:

    {"mujoco": "3.8.0", "library": "<path of the libmujoco gym-aloha's mujoco loaded>",
     "actions": [[14 floats] x N],
     "trace": [{"joints": [14], "objects": [7 or 14], "reward": r} x (N + 1)],
     "frames": {"k": {"width": 640, "height": 480, "rgb": "<base64 of H*W*3 bytes>"}}}

The actions are a joint trajectory made the way ACT's record_sim_episodes.py
makes its scripted demonstrations: ACT's scripted policy (PickAndTransferPolicy,
InsertionPolicy: waypoints for the grippers' mocap bodies, interpolated
linearly; the grasps 3 cm (cube) and 1.5 cm (peg) lower than ACT's, where the
fingers reach them on MuJoCo 3.8) drives gym-aloha's end-effector task (the rig's _end_effector_ MJCF
with mocap welds), and the joint positions it records, with the grippers'
normalised controls in place of their positions, are the joint actions. Those
actions are then replayed on gym-aloha's own joint-position env
(gym_aloha/AlohaTransferCube-v0, AlohaInsertion-v0, reset with the seed, which
samples the object poses with gym-aloha's sample_box_pose /
sample_insertion_pose), and `trace` is what that env reports: entry 0 after
reset, entry k after step k: agent_pos (the 14 joints, grippers normalised),
the objects' free-joint qpos (physics.data.qpos[16:]) and the step's reward.

Rendering: gym-aloha renders three 480x640 cameras at every step (about 80 ms
each on llvmpipe), which the physics never reads. This driver swaps
Physics.render for a stub while it steps and renders camera `top` at 480x640
itself (dm_control's real render) only at the steps listed in `frames`.
"""
import base64
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
from dm_control import mujoco as dm_mujoco  # noqa: E402
from dm_control.rl import control  # noqa: E402

import gym_aloha  # noqa: E402,F401  (registers the envs)
from gym_aloha import constants  # noqa: E402
from gym_aloha.tasks import sim_end_effector  # noqa: E402
from gym_aloha.utils import sample_box_pose, sample_insertion_pose  # noqa: E402


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def quat_axis(axis, degrees):
    h = np.radians(degrees) / 2
    return np.concatenate([[np.cos(h)], np.sin(h) * np.asarray(axis, dtype=float)])


def waypoints_transfer_cube(first):
    left0, right0 = first["mocap_pose_left"], first["mocap_pose_right"]
    box = np.array(first["env_state"])[:3]
    pick = quat_mul(right0[3:], quat_axis([0, 1, 0], -60))
    meet_left = quat_axis([1, 0, 0], 90)
    meet = np.array([0, 0.5, 0.25])
    left = [
        (0, left0[:3], left0[3:], 0),
        (100, meet + [-0.1, 0, -0.02], meet_left, 1),
        (260, meet + [0.02, 0, -0.02], meet_left, 1),
        (310, meet + [0.02, 0, -0.02], meet_left, 0),
        (360, meet + [-0.1, 0, -0.02], np.array([1, 0, 0, 0]), 0),
        (400, meet + [-0.1, 0, -0.02], np.array([1, 0, 0, 0]), 0),
    ]
    right = [
        (0, right0[:3], right0[3:], 0),
        (90, box + [0, 0, 0.08], pick, 1),
        (130, box + [0, 0, -0.045], pick, 1),
        (170, box + [0, 0, -0.045], pick, 0),
        (200, meet + [0.05, 0, 0], pick, 0),
        (220, meet, pick, 0),
        (310, meet, pick, 1),
        (360, meet + [0.1, 0, 0], pick, 1),
        (400, meet + [0.1, 0, 0], pick, 1),
    ]
    return left, right


def waypoints_insertion(first):
    left0, right0 = first["mocap_pose_left"], first["mocap_pose_right"]
    state = np.array(first["env_state"])
    peg, socket = state[:3], state[7:10]
    pick_right = quat_mul(right0[3:], quat_axis([0, 1, 0], -60))
    pick_left = quat_mul(left0[3:], quat_axis([0, 1, 0], 60))
    meet = np.array([0, 0.5, 0.15])
    lift = 0.00715
    left = [
        (0, left0[:3], left0[3:], 0),
        (120, socket + [0, 0, 0.08], pick_left, 1),
        (170, socket + [0, 0, -0.03], pick_left, 1),
        (220, socket + [0, 0, -0.03], pick_left, 0),
        (285, meet + [-0.1, 0, 0], pick_left, 0),
        (340, meet + [-0.05, 0, 0], pick_left, 0),
        (400, meet + [-0.05, 0, 0], pick_left, 0),
    ]
    right = [
        (0, right0[:3], right0[3:], 0),
        (120, peg + [0, 0, 0.08], pick_right, 1),
        (170, peg + [0, 0, -0.045], pick_right, 1),
        (220, peg + [0, 0, -0.045], pick_right, 0),
        (285, meet + [0.1, 0, lift], pick_right, 0),
        (340, meet + [0.05, 0, lift], pick_right, 0),
        (400, meet + [0.05, 0, lift], pick_right, 0),
    ]
    return left, right


def interpolate(points, t):
    for (t0, x0, q0, g0), (t1, x1, q1, g1) in zip(points, points[1:]):
        if t0 <= t < t1:
            f = (t - t0) / (t1 - t0)
            x0, x1, q0, q1 = map(np.asarray, (x0, x1, q0, q1))
            return np.concatenate([x0 + (x1 - x0) * f, q0 + (q1 - q0) * f, [g0 + (g1 - g0) * f]])
    _, x, q, g = points[-1]
    return np.concatenate([x, q, [g]])


def stub_render(physics):
    """Physics.render returns a blank frame while stepping (see the module's doc)."""
    physics.render = lambda *a, **k: np.zeros((1, 1, 3), dtype=np.uint8)


def scripted_actions(task, seed, steps):
    """ACT's record_sim_episodes: the joint actions of a scripted end-effector episode."""
    assets = constants.ASSETS_DIR
    if task == "transfer_cube":
        xml, cls, plan = "bimanual_viperx_end_effector_transfer_cube.xml", \
            sim_end_effector.TransferCubeEndEffectorTask, waypoints_transfer_cube
        sim_end_effector.sample_box_pose = lambda: sample_box_pose(seed)
    else:
        xml, cls, plan = "bimanual_viperx_end_effector_insertion.xml", \
            sim_end_effector.InsertionEndEffectorTask, waypoints_insertion
        sim_end_effector.sample_insertion_pose = lambda: sample_insertion_pose(seed)
    physics = dm_mujoco.Physics.from_xml_path(str(assets / xml))
    stub_render(physics)
    env = control.Environment(physics, cls(), float("inf"), control_timestep=constants.DT,
                              n_sub_steps=None, flat_observation=False)
    ts = env.reset()
    left, right = plan(ts.observation)
    episode = [ts]
    for t in range(steps):
        action = np.concatenate([interpolate(left, t), interpolate(right, t)])
        ts = env.step(action)
        episode.append(ts)
    actions = []
    for ts in episode[:steps]:
        joints = np.array(ts.observation["qpos"], dtype=float)
        ctrl = ts.observation["gripper_ctrl"]
        joints[6] = constants.normalize_puppet_gripper_position(ctrl[0])
        joints[13] = constants.normalize_puppet_gripper_position(ctrl[2])
        actions.append([float(v) for v in joints])
    return actions


def main():
    req = json.load(sys.stdin)
    task, seed, steps = req["task"], int(req["seed"]), int(req["steps"])
    if task not in ("transfer_cube", "insertion") or not 1 <= steps <= 1000:
        sys.exit(f"driver.py: task {task!r} or steps {steps} out of range")
    actions = req.get("actions") or scripted_actions(task, seed, steps)
    env_id = {"transfer_cube": "gym_aloha/AlohaTransferCube-v0", "insertion": "gym_aloha/AlohaInsertion-v0"}[task]
    env = gym.make(env_id, obs_type="pixels_agent_pos", max_episode_steps=steps + 1)
    physics = env.unwrapped._env.physics
    render = physics.render
    stub_render(physics)
    frames_at = set(int(k) for k in req.get("frames", []))
    frames = {}

    def record(obs, reward):
        t = len(trace)
        if t in frames_at:
            rgb = render(height=480, width=640, camera_id="top")
            frames[str(t)] = {"width": 640, "height": 480,
                              "rgb": base64.b64encode(np.ascontiguousarray(rgb).tobytes()).decode()}
        trace.append({"joints": [float(v) for v in obs["agent_pos"]],
                      "objects": [float(v) for v in physics.data.qpos[16:]],
                      "reward": float(reward)})

    trace = []
    obs, _ = env.reset(seed=seed)
    record(obs, 0)
    for a in actions[:steps]:
        obs, reward, _, _, _ = env.step(np.array(a, dtype=float))
        record(obs, reward)
    library = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
    json.dump({"mujoco": mujoco.__version__, "library": library, "actions": actions,
               "trace": trace, "frames": frames}, sys.stdout)


if __name__ == "__main__":
    main()
