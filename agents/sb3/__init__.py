"""stable-baselines3 training and evaluation of exploration policies on ``GPOcc/Explore-v0``."""

# Here, not in policy_io: the evaluation CLI shows it without importing torch or SB3.
TRUST_PICKLE_HELP = (
    "allow loading SB3 .zip policies: their 'data' is cloudpickled, so loading one runs any code its "
    "author put in it; use only for files you made or trust (the weights-only policy.pt + policy.json "
    "that training writes need no such trust)"
)
