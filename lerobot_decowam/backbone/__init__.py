"""The FastWAM backbone: its frozen parts per preset and verified Stage-1 references."""
