# The shipped executor config (gaze_autonomy/autonomy/config/executor.yaml) with the operator's
# confirm: an armed pair is shown to the operator and planned only on their confirm button
# (the operator presses it when the pair is what they want, vetoes it otherwise). Keys left
# out take ExecutorConfig's defaults, which equal the shipped file's but for the threshold.
#   gaze-autonomy loop-eval ... --executor-config docs/studies/loop_trigger/executor_confirm.yaml
threshold: 0.5
confirm_required: true
