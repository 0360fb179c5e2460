"""What a training run is and leaves behind: `TrainConfig` and its named presets
(train_config.py), checkpoints (checkpoint.py) and the metrics log (run_log.py)."""
