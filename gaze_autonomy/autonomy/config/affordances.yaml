# What the arm may do with what it holds: the paper's "Specificity" lookup table as data.
#
# move: carrying the held object to the target puts it where the goal kind says
#   spoon_into  - the spoon's bowl inside the container, below its rim
#   spout_over  - the held container upright, its pour point above the target's mouth
#   above_seat  - a lid or cap upright, 3 cm above its container's lid_seat
#   aim_at      - the held bottle upright beside the target, its nozzle facing it
# manipulate: the subverbs allowed for (held, target). Where several are allowed (the paper:
#   pitcher + held spoon -> stir or scoop) a subverb hint picks one; without a hint the
#   first whose `when` holds is taken (held_seated: the held lid is on the target now;
#   held_unseated: it is not; loaded: the held spoon carries what it scooped and has not
#   dropped it yet; empty: it does not).
# A pair not listed here is refused with a reason and no motion.
move:
  - {held: spoon, targets: [mug, pitcher, coffee_can], goal: spoon_into}
  - {held: pitcher, targets: [mug], goal: spout_over}
  - {held: spray_bottle, targets: [mug], goal: spout_over}
  - {held: spray_bottle, targets: [sponge], goal: aim_at}
  - {held: pitcher_lid, targets: [pitcher], goal: above_seat}
  - {held: coffee_can_lid, targets: [coffee_can], goal: above_seat}
  - {held: spray_bottle_cap, targets: [spray_bottle], goal: above_seat}
manipulate:
  - held: spoon
    targets: [mug, pitcher]
    subverbs: [{name: stir, when: empty}, {name: scoop, when: empty}, {name: drop, when: loaded}]
  - held: spoon
    targets: [coffee_can]
    subverbs: [{name: scoop, when: empty}]
  - held: pitcher
    targets: [mug]
    subverbs: [{name: pour}]
  - held: spray_bottle
    targets: [mug]
    subverbs: [{name: pour}]
  - held: spray_bottle
    targets: [sponge]
    subverbs: [{name: spray}]
  - held: pitcher_lid
    targets: [pitcher]
    subverbs: [{name: open, when: held_seated}, {name: close, when: held_unseated}]
  - held: coffee_can_lid
    targets: [coffee_can]
    subverbs: [{name: open, when: held_seated}, {name: close, when: held_unseated}]
  - held: spray_bottle_cap
    targets: [spray_bottle]
    subverbs:
      - {name: unscrew, when: held_seated}
      - {name: lift, when: held_seated}
      - {name: insert, when: held_unseated}
      - {name: screw, when: held_seated}
