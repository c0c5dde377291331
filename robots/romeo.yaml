# Aldebaran Romeo (example-robot-data romeo_description), every joint free: legs 6 DoF,
# arms 7 DoF, trunk, neck, head and fingers as body joints. nv = 61: the top of the scaling
# sweep of `wbqp bench`.
name: romeo
urdf: romeo_description/urdf/romeo.urdf
srdf: romeo_description/srdf/romeo.srdf
body_frame: body
limbs:
  left_foot:
    end_frame: l_sole
    joints: [LHipYaw, LHipRoll, LHipPitch, LKneePitch, LAnklePitch, LAnkleRoll]
  right_foot:
    end_frame: r_sole
    joints: [RHipYaw, RHipRoll, RHipPitch, RKneePitch, RAnklePitch, RAnkleRoll]
  left_hand:
    end_frame: l_wrist
    joints: [LShoulderPitch, LShoulderYaw, LElbowRoll, LElbowYaw, LWristRoll, LWristYaw,
             LWristPitch]
  right_hand:
    end_frame: r_wrist
    joints: [RShoulderPitch, RShoulderYaw, RElbowRoll, RElbowYaw, RWristRoll, RWristYaw,
             RWristPitch]
locked_joints: []
body_joints: [TrunkYaw, NeckYaw, NeckPitch, HeadPitch, HeadRoll,
              LFinger21, LFinger22, LFinger23, LFinger31, LFinger32, LFinger33, LHand,
              LFinger12, LFinger13, LThumb1, LThumb2, LThumb3,
              RFinger21, RFinger22, RFinger23, RFinger31, RFinger32, RFinger33, RHand,
              RFinger12, RFinger13, RThumb1, RThumb2, RThumb3]
nominal:
  srdf_state: half_sitting
soles:   # ankle roll links' collision-mesh bounding boxes (mesh in cm), in the sole frames [m]
  left_foot: {x: [-0.089, 0.155], y: [-0.056, 0.071], z: 0.0}
  right_foot: {x: [-0.089, 0.155], y: [-0.071, 0.056], z: 0.0}
