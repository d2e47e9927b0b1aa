# Seeds on `n_jobs` loky worker processes of this machine (joblib).
name: local
