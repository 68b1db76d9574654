"""Open-loop replay evaluation of DECOWAM and FastWAM checkpoints on a dataset split."""
