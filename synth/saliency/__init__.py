"""Action-conditioned saliency of the teacher (captum) and the masking validation."""
