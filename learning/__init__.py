"""The paper's imitation-learning plug-in: encoders, each-layer-input LSTM, training, evaluation."""
