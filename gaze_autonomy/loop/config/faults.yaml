# The battery's faults (loop/faults.py, FaultConfig): what each does and how strong it is.
#
# dropout: the tracker loses the eye in bursts of dropout_burst_s, starting as a Poisson
#   process at dropout_rate_per_min (6/min: one burst every 10 s on average, ~5 % of samples
#   lost; on top of the operator's own blinks and short dropouts).
dropout_rate_per_min: 6.0
dropout_burst_s: 0.5
# noise: the tracker's precision raised to noise_precision_deg, in the simulated tracker's own
#   sense (human/tracker.py: RMS sample-to-sample angular distance, each axis s.d. half of
#   it). White noise of RMS sqrt(noise^2 - base^2) is added, base_precision_deg being the
#   operator's own (subjects draw 0.08-0.13 deg).
noise_precision_deg: 1.5
base_precision_deg: 0.1
# offset: a calibration error, every ray turned by offset_deg in one seeded direction.
offset_deg: 2.0
# latency: the tracker's samples delivered latency_s late (a delay line, linear between
#   samples); the head pose is not delayed.
latency_s: 0.030
# nudge: the reach's target moved nudge_m horizontally (seeded direction) once the reach runs.
nudge_m: 0.03
