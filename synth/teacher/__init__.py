"""The teacher pi_T: train (SB3 PPO) or load it, freeze its best checkpoint, roll out D."""
