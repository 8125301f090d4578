"""stable-baselines3 training and evaluation of exploration policies on ``GPOcc/Explore-v0``."""
