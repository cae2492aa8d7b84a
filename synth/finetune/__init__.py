"""Training routed graphs: PPO fine-tuning of a distilled graph (and, later, hard routing over a pool)."""
