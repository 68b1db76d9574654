"""Evaluation: open-loop replay of DECOWAM and FastWAM checkpoints on a dataset split, and
`scripted_policy`, a LeRobot policy that plays given actions in `lerobot-eval` (baselines, simulator checks)."""
