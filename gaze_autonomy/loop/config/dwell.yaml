# The dwell trigger (loop/dwell.py, DwellConfig): the gaze interface common in assistive robots.
# A fixation held on one object for dwell_s triggers the next allowable primitive on it.
#
# dwell_s: how long the gaze must stay on one object (s). One second is the usual choice for
#   gaze-selection interfaces (long enough that ordinary fixations, median ~0.4 s, rarely reach
#   it; short enough not to tire).
dwell_s: 1.0
# hold_s: how long the fired pair is held at probability 1 on the executor's input (s); it must
#   outlast the executor's own dwell (executor.yaml dwell_s, 0.25 s) plus one of its periods.
hold_s: 0.5
# max_gap_s: the gaze may leave the object (a blink, a dropout, a sample on its neighbour) for
#   this long and come back without breaking the fixation (s), as dwell interfaces bridge
#   blinks and tracker flicker. 0: every sample of the dwell must be on the object.
max_gap_s: 0.2
# capture_deg: an object whose centre lies within this angle of the gaze ray counts as looked
#   at (the nearest one), else the object the ray hits: each object's area of interest grown by
#   the tracker's error. Measured in the loop (powdered_drink, operator seed 0, 25 s looking at
#   the pitcher lid): the lid's centre is a median 3.2 deg from the ray (1-1.5 deg calibration
#   bias plus parallax) and the ray hits the table behind it 60 % of the time; with 4 deg and
#   max_gap_s 0.2 the first dwell on it completes after 1.0 s, with 0 deg none did in 60 s.
capture_deg: 4.0
