# The primitive executor's triggering rules (schema: gaze_autonomy/autonomy/config.py,
# ExecutorConfig). Probabilities are the recogniser's pair probabilities (or the product of
# its verb and target marginals).
# A pair arms when its probability stays >= threshold for dwell_s ...
threshold: 0.6
dwell_s: 0.25
# ... and a pair that has fired (or is armed) counts as gone only below threshold - hysteresis:
# a flicker around the threshold neither re-fires nor disarms it.
hysteresis: 0.15
# Whether an armed pair waits for the operator's confirm button before it is planned.
confirm_required: false
# The executor's periodic update (s): a veto or stop acts within one period.
period_s: 0.01
# A reach may be retargeted while it is still in its approach transit.
allow_retarget: true
# The tool (gripper grasp frame) speed bound near a person (ISO/TS 15066 reduced speed).
max_tool_speed_m_s: 0.25
