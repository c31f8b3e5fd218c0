"""The seed paper's published figures, typed in from its text, for every table to show beside ours.

Source: the seed paper (../shared/paper/000_5058eb7c5e1d4efb.txt). Each constant says where in
it the numbers stand. Percentages as printed; None where the paper gives no number (its
figures are plots whose values the text does not state).
"""

VERBS = ("reach", "move", "set_down", "manipulate")
TARGETS = ("object_1", "object_2", "object_3", "support_surface")

# Table 2, "The RNN performance for intra- and inter-activity recognition ... F1-scores (%)";
# keys (training activity, testing activity); "average" is the paper's support-weighted
# average ("Weighted averages of F1-scores that account for the number of data samples").
TABLE_2 = {
    ("1", "1"): {
        "reach": 74.8,
        "move": 66.8,
        "set_down": 72.1,
        "manipulate": 82.7,
        "verb_average": 77.4,
        "object_1": 86.3,
        "object_2": 85.8,
        "object_3": 70.1,
        "support_surface": 72.2,
        "target_average": 82.8,
    },
    ("1", "2"): {
        "reach": 52.9,
        "move": 36.6,
        "set_down": 49.3,
        "manipulate": 73.7,
        "verb_average": 60.3,
        "object_1": 72.1,
        "object_2": 80.7,
        "object_3": 41.7,
        "support_surface": 56.9,
        "target_average": 73.0,
    },
    ("1", "3"): {
        "reach": 54.8,
        "move": 61.1,
        "set_down": 45.3,
        "manipulate": 72.7,
        "verb_average": 63.6,
        "object_1": 78.0,
        "object_2": 83.6,
        "object_3": 52.5,
        "support_surface": 49.8,
        "target_average": 74.9,
    },
    ("2", "2"): {
        "reach": 56.5,
        "move": 59.5,
        "set_down": 59.6,
        "manipulate": 81.4,
        "verb_average": 68.6,
        "object_1": 80.2,
        "object_2": 87.2,
        "object_3": 55.2,
        "support_surface": 69.3,
        "target_average": 81.1,
    },
    ("2", "1"): {
        "reach": 40.9,
        "move": 48.0,
        "set_down": 39.5,
        "manipulate": 73.9,
        "verb_average": 59.9,
        "object_1": 81.3,
        "object_2": 76.0,
        "object_3": 56.6,
        "support_surface": 48.0,
        "target_average": 72.8,
    },
    ("2", "3"): {
        "reach": 55.6,
        "move": 60.5,
        "set_down": 44.4,
        "manipulate": 71.8,
        "verb_average": 63.1,
        "object_1": 77.4,
        "object_2": 80.8,
        "object_3": 56.8,
        "support_surface": 46.6,
        "target_average": 73.4,
    },
}
TABLE_2_COLUMNS = (("1", "1"), ("1", "2"), ("1", "3"), ("2", "2"), ("2", "1"), ("2", "3"))

# Results, "Intra-Activity Recognition" (the text on Figure 5, Activity 1, 77,774 steps):
# "Manipulate (precision: 90%, recall: 77%) and the TO class Object 1 (precision: 86%,
# recall: 86%) ... overall accuracy (verb: 77%, TO: 83%)"; the class proportions "15% for
# Reach, 17% for Move, 13% for Set down, and 55% for Manipulate ... 44% for Object 1, 34%
# for Object 2, 9% for Object 3, and 13% for Support surface".
FIGURE_5 = {
    "accuracy": {"verb": 77.0, "target": 83.0},
    "precision": {"manipulate": 90.0, "object_1": 86.0},
    "recall": {"manipulate": 77.0, "object_1": 86.0},
    "proportion": {
        "reach": 15.0,
        "move": 17.0,
        "set_down": 13.0,
        "manipulate": 55.0,
        "object_1": 44.0,
        "object_2": 34.0,
        "object_3": 9.0,
        "support_surface": 13.0,
    },
    "steps": 77774,
}

# Figure 6 as the text gives it. Results, "Effect of Input Features on Recognition Accuracy":
# HO alone: "F1-scores for 'Set down' and 'Object 3' being < 10%"; GO alone: "'Set down,'
# 'Object 3,' and 'Support surface' only reaching values near 22%". Discussion: "The
# addition of GOA and GOAS substantially improved the average F1-score from 64% to 77% for
# verb and from 71 to 83% for target object" (HO+GO -> all four).
FIGURE_6 = {
    "HO+GO": {"verb_average": 64.0, "target_average": 71.0},
    "HO+GO+GOA+GOAS": {"verb_average": 77.0, "target_average": 83.0},
    "HO": {"set_down": "< 10", "object_3": "< 10"},
    "GO": {"set_down": "~22", "object_3": "~22", "support_surface": "~22"},
}

# Figure 8 as the text gives it. Discussion: "The average observational latency for verb
# recognition was 120 ms ... for target object was -50 ms" (all features); "For the verb
# and target object, the observational latency dropped by an average of 108 and 112 ms"
# with GOA/GOAS; Results: "Wilcoxon signed-rank test ... with a total of 714 action
# primitives. The one-tailed p-values for the verbs and target objects were all less than
# the α level of 0.05 except for the target object of pitcher lid"; pooled target latency
# "not statistically significantly less than zero (p = 0.075)".
FIGURE_8 = {
    "mean_latency_ms": {"verb": 120.0, "target": -50.0},
    "mean_drop_ms": {"verb": 108.0, "target": 112.0},
    "primitives": 714,
    "not_significant": ["pitcher_lid"],
    "alpha": 0.05,
}

# Figure 4 as the text gives it (Results, "Effect of Time Window Size"): verb F1 rises from
# 80 ms to 0.5 s and then barely changes (except Set down); Object 3's F1 "continuously
# increased from ~30% to 80% until the window size reached 1.8 s"; w = 1.25 s was chosen.
FIGURE_4 = {
    "verb_plateau_steps": 30,
    "object_3_f1": {"w5": 30.0, "w108": 80.0},
    "chosen_steps": 75,
}

# Discussion (after Ryoo 2011): "minimum observation ratios of 18 and 5% were needed to
# achieve an accuracy of 60% for each the verb and the target object".
OBSERVATION_RATIO = {"level": 60.0, "verb": 18.0, "target": 5.0}

# Earliness is beyond the paper; issue 7 quotes later work reporting 99 % of reach targets
# recognised before the hand arrives (no number for "before the hand starts moving").
EARLINESS = {"share_before_arrival": 99.0}
