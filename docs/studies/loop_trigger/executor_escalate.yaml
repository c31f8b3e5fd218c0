# The shipped executor config (gaze_autonomy/autonomy/config/executor.yaml) with escalation to
# confirm: triggers fire on the recogniser's output alone until the operator has vetoed two of
# them within 30 s; from then on an armed pair is shown and planned only on the operator's
# confirm (they press it when the pair is what they want, veto it otherwise), until 30 s pass
# without a veto. Keys left out take ExecutorConfig's defaults, which equal the shipped file's
# but for the threshold.
#   gaze-autonomy loop-eval ... --executor-config docs/studies/loop_trigger/executor_escalate.yaml
threshold: 0.5
confirm_after_vetoes: 2
confirm_window_s: 30.0
