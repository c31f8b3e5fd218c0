"""Action primitive recognition: the LSTM recogniser, its training, checkpoints and inference."""
