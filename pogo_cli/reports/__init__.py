"""Paper tables and figures: pure functions from DataFrames (and model parameters) to tables / Figures."""
