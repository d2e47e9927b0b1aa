"""Published numbers to compare against, embedded so reports need no outside file at run time.

LEARNED_PARAMS: the paper's Table II (spring constant in N/m, damping ratio),
and the learned designs' heights (m) of the original code's 100-seed runs
(the paper prints no heights; these come from the authors' run logs, docs/study.md).
"""

# (space, reward) -> (spring constant mean, std, damping ratio mean, std, height mean, std)
LEARNED_PARAMS = {
    ("narrow", "height"): (3.62e3, 3.82e1, 3.37e-4, 2.11e-3, 0.11645, 0.00082),
    ("narrow", "target"): (7.74e3, 1.24e3, 4.55e-3, 6.49e-3, 0.09972, 0.00172),
    ("broad", "height"): (3.55e3, 4.86e1, 7.53e-3, 8.86e-6, 0.11350, 0.00024),
    ("broad", "target"): (7.07e3, 2.16e2, 7.54e-3, 3.27e-5, 0.10027, 0.00062),
}

# Table I as printed in the paper (hyperparameter -> printed value).
TABLE_I = {
    "learning_rate": "0.001",
    "learning_starts": "100 steps",
    "batch_size": "100 transitions",
    "tau": "0.005",
    "gamma": "0.99",
    "train_freq": "1:episode",
    "gradient_steps": "proportional to training frequency",
    "action_noise": "None",
    "policy_delay": "1 : 2 Q-function updates",
    "target_policy_noise": "0.2",
    "target_noise_clip": "0.5",
    "seeds": "100 random seeds",
}
