# Optuna 5's NSGAIISampler (a genetic algorithm with non-dominated sorting and
# crowding distance), seeded from the trial seed; Optuna's defaults.
name: nsga2
population_size: 50        # designs per generation
mutation_prob: null        # null: 1 / number of variables
crossover_prob: 0.9        # Optuna's default (uniform crossover)
swapping_prob: 0.5
