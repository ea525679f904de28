"""The paper's imitation-learning plug-in: encoders, each-layer-input LSTM, training, the policy
runner, autonomous mode (``bilateral-run``), evaluation, attribution, checkpoint averaging
(``bilateral-average``) and the demo pipeline."""
