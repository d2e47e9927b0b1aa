# Optuna 5's RandomSampler through ask-and-tell: independent uniform designs
# inside the space's bounds, seeded from the trial seed. No settings.
name: random
