# The safety monitor's thresholds (gaze_autonomy/autonomy/safety.py, SafetyConfig; SI units).
# Why each value: gaze_autonomy/autonomy/README.md, "Safety monitor".

# SAP enforces joint limits as soft constraints: a joint resting on its limit sits a hair beyond.
joint_position_tolerance_rad: 0.001
# Of the hardware velocity limits (1.3963 rad/s joints 1-4, 1.2218 rad/s joints 5-7).
joint_velocity_fraction: 1.0
# ISO 10218 / ISO/TS 15066 reduced speed at the tool near a person; the monitor trips at
# limit - margin so that the one control period it takes to react still ends below the limit.
tool_speed_limit_m_s: 0.25
tool_speed_margin_m_s: 0.0
# The arm's links never touch the table or an object.
arm_min_distance_m: 0.001
# The gripper and the held object touch things to grasp, set down and stir; no deeper than this.
hand_max_penetration_m: 0.003
# Outside the head sphere: the stopping distance from 250 mm/s at the arm's 0.4 m/s^2 Cartesian
# deceleration (78 mm) plus one control period (2.5 mm), rounded up.
head_min_distance_m: 0.10
# Commanded vs measured joint positions. Free motion is tracked within 0.01 rad; twisting a
# held lid on its container and stirring lag up to 0.054 rad at joint 7 (measured on the
# executor's scripted activities): 0.08 leaves 1.5x that.
tracking_error_rad: 0.08
# Distances to the table and objects are computed up to this bound; the clearance_m output
# saturates there (the head at head_min_distance_m + this).
clearance_query_m: 0.05
