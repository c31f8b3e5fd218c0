"""The closed loop: simulated operator + gaze + features + recogniser + executor + station."""
