# Activity 2 of the paper: make instant coffee (coffee can, coffee can lid, mug, spoon).
#
# World frame: z up, metres. The user sits at the table's near edge (x = 0) facing +x; the
# table top (1.2 m x 0.8 m) spans x 0 .. 1.2, y -0.4 .. 0.4 at z = 0.75. The arm is mounted
# like a wheelchair arm: beside the seat on the user's right (-y), just below the table top
# and a little behind its near edge. The mug handle points to the user's right, toward the arm.
name: instant_coffee
activity: instant_coffee
table:
  xyz: [0.6, 0.0, 0.75]
arm_base:
  xyz: [-0.10, -0.40, 0.70]
# Kinova's compact 'retract' posture (0, -20, 180, -146, 0, -50, 90 deg): folded beside the
# seat, gripper down at the table's near corner, clear of the table and of the user's view.
q_home_rad: [0.0, -0.349, 3.142, -2.548, 0.0, -0.873, 1.571]
objects:
  - name: coffee_can
    pose: {xyz: [0.30, 0.0, 0.75], rpy_deg: [0.0, 0.0, 180.0]}
  - name: coffee_can_lid
    seated_on: coffee_can
  - name: mug
    pose: {xyz: [0.22, -0.20, 0.75], rpy_deg: [0.0, 0.0, -90.0]}
  - name: spoon
    pose: {xyz: [0.12, -0.06, 0.75], rpy_deg: [0.0, 0.0, 0.0]}
# Eyes 0.45 m above the table top, 0.35 m behind its near edge, pitched 35 degrees down.
head:
  xyz: [-0.35, 0.0, 1.20]
  rpy_deg: [0.0, 35.0, 0.0]
time_step_s: 0.01
contact_model: point
# The person's head as a sphere the safety monitor keeps the robot clear of (placed from
# head: centre 7 cm behind and 2 cm below the eyes; give center_xyz to place it yourself).
person_head: {radius_m: 0.15}
