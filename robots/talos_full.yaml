# Talos with torso, head and grippers free: the QP moves them (posture level), FSEM holds
# them still, as the paper's body. nv = 38.
name: talos_full
urdf: talos_data/robots/talos_reduced.urdf   # relative to example-robot-data's robots/ folder
srdf: talos_data/srdf/talos.srdf
body_frame: base_link
limbs:
  left_foot:
    end_frame: left_sole_link
    joints: [leg_left_1_joint, leg_left_2_joint, leg_left_3_joint, leg_left_4_joint,
             leg_left_5_joint, leg_left_6_joint]
  right_foot:
    end_frame: right_sole_link
    joints: [leg_right_1_joint, leg_right_2_joint, leg_right_3_joint, leg_right_4_joint,
             leg_right_5_joint, leg_right_6_joint]
  left_hand:
    end_frame: gripper_left_base_link
    joints: [arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint,
             arm_left_5_joint, arm_left_6_joint, arm_left_7_joint]
  right_hand:
    end_frame: gripper_right_base_link
    joints: [arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint,
             arm_right_5_joint, arm_right_6_joint, arm_right_7_joint]
locked_joints: []
body_joints: [torso_1_joint, torso_2_joint, head_1_joint, head_2_joint,
              gripper_left_joint, gripper_right_joint]
nominal:
  srdf_state: half_sitting
soles:   # rectangle in the foot's end frame [m]; z is the sole plane's height in that frame
  left_foot: {x: [-0.105, 0.105], y: [-0.065, 0.065], z: 0.0}
  right_foot: {x: [-0.105, 0.105], y: [-0.065, 0.065], z: 0.0}
