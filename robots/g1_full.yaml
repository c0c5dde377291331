# Unitree G1 with its waist free: the QP moves it (posture level), FSEM holds it still. nv = 35.
name: g1_full
urdf: g1_description/urdf/g1_29dof_rev_1_0.urdf
body_frame: pelvis
limbs:
  left_foot:
    end_frame: left_ankle_roll_link
    joints: [left_hip_pitch_joint, left_hip_roll_joint, left_hip_yaw_joint, left_knee_joint,
             left_ankle_pitch_joint, left_ankle_roll_joint]
  right_foot:
    end_frame: right_ankle_roll_link
    joints: [right_hip_pitch_joint, right_hip_roll_joint, right_hip_yaw_joint, right_knee_joint,
             right_ankle_pitch_joint, right_ankle_roll_joint]
  left_hand:
    end_frame: left_rubber_hand
    joints: [left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint,
             left_elbow_joint, left_wrist_roll_joint, left_wrist_pitch_joint,
             left_wrist_yaw_joint]
  right_hand:
    end_frame: right_rubber_hand
    joints: [right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint,
             right_elbow_joint, right_wrist_roll_joint, right_wrist_pitch_joint,
             right_wrist_yaw_joint]
locked_joints: []
body_joints: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint]
nominal:
  # No SRDF ships with G1. Knees bent 0.6 rad with hip and ankle pitch at -0.3 rad keeps the
  # soles parallel to the pelvis; elbows bent, arms slightly abducted, away from the
  # straight-arm singularity.
  joints:
    left_hip_pitch_joint: -0.3
    left_knee_joint: 0.6
    left_ankle_pitch_joint: -0.3
    right_hip_pitch_joint: -0.3
    right_knee_joint: 0.6
    right_ankle_pitch_joint: -0.3
    left_shoulder_pitch_joint: 0.2
    left_shoulder_roll_joint: 0.2
    left_elbow_joint: 0.6
    right_shoulder_pitch_joint: 0.2
    right_shoulder_roll_joint: -0.2
    right_elbow_joint: 0.6
soles:   # from the URDF's contact spheres, in the ankle roll link frame [m]
  left_foot: {x: [-0.05, 0.12], y: [-0.03, 0.03], z: -0.03}
  right_foot: {x: [-0.05, 0.12], y: [-0.03, 0.03], z: -0.03}
