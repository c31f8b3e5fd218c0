# The dwell trigger (loop/dwell.py, DwellConfig): the gaze interface common in assistive robots.
# A fixation held on one object for dwell_s triggers the next allowable primitive on it.
#
# dwell_s: how long the gaze must stay on one object, in continuous valid samples (s). One
#   second is the usual choice for gaze-selection interfaces (long enough that ordinary
#   fixations, median ~0.4 s, rarely reach it; short enough not to tire).
dwell_s: 1.0
# hold_s: how long the fired pair is held at probability 1 on the executor's input (s); it must
#   outlast the executor's own dwell (executor.yaml dwell_s, 0.25 s) plus one of its periods.
hold_s: 0.5
# max_gap_s: invalid samples (a blink, a dropout) this long or shorter do not break a
#   fixation (s). 0: every sample of the dwell must be valid.
max_gap_s: 0.0
