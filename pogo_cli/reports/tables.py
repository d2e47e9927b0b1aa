"""The paper's tables as DataFrames with stable column names."""

from __future__ import annotations

import json

import pandas as pd

from pogo_cli.physics.command import CommandParams
from pogo_cli.physics.params import ROD_DESIGN, ModelParams
from pogo_cli.reports.published import LEARNED_PARAMS, TABLE_I

#: The learned designs' rod columns (the spring constant in N/m, the damping ratio).
_STIFFNESS, _DAMPING = ROD_DESIGN

LEARNED_COLUMNS = [
    "experiment", "space", "reward", "seeds",
    "spring_k_mean", "spring_k_std", "paper_spring_k_mean", "paper_spring_k_std",
    "zeta_mean", "zeta_std", "paper_zeta_mean", "paper_zeta_std",
    "height_mean", "height_std", "original_height_mean", "original_height_std",
]


def learned_params(learned: pd.DataFrame, paper_cases: dict | None = None) -> pd.DataFrame:
    """Table II: per experiment, mean and std (ddof=0) over seeds of the learned design and height.

    ``learned`` has v_learned_designs' columns. The paper's published values
    (and the original runs' heights) sit in the adjacent ``paper_*`` /
    ``original_*`` columns of the experiments that are one of its cases
    (``paper_cases``: experiment id -> (space, reward)); they are empty for
    every other experiment (another model, space, command or learner).
    """
    rows = []
    for (_, name, space, reward), g in learned.groupby(
            ["experiment_id", "experiment", "space", "reward_name"], sort=True):
        case = (paper_cases or {}).get(int(_))
        paper = LEARNED_PARAMS.get(case, (None,) * 6)
        rows.append([name, space, reward, len(g),
                     g[_STIFFNESS].mean(), g[_STIFFNESS].std(ddof=0), paper[0], paper[1],
                     g[_DAMPING].mean(), g[_DAMPING].std(ddof=0), paper[2], paper[3],
                     g.height.mean(), g.height.std(ddof=0), paper[4], paper[5]])
    return pd.DataFrame(rows, columns=LEARNED_COLUMNS)


def _fmt(value) -> str:
    if isinstance(value, list):
        if len(value) == 2 and isinstance(value[1], str):
            return f"{value[0]}:{value[1]}"
        return "[" + ", ".join(str(v) for v in value) + "]"
    return "None" if value is None else str(value)


HYPERPARAMETERS = ["learning_rate", "learning_starts", "batch_size", "tau", "gamma", "train_freq",
                   "gradient_steps", "action_noise", "policy_delay", "target_policy_noise",
                   "target_noise_clip", "buffer_size", "net_arch", "init_obs_dim", "episodes",
                   "seeds"]


def hyperparameters(experiments: pd.DataFrame) -> pd.DataFrame:
    """Table I as each stored experiment used it (from its stored config).

    Columns: ``hyperparameter``, ``paper`` (Table I as printed), then one
    column per experiment, named after it.
    """
    table = {"hyperparameter": HYPERPARAMETERS,
             "paper": [TABLE_I.get(h, "") for h in HYPERPARAMETERS]}
    for _, exp in experiments.iterrows():
        config = exp["config"] if isinstance(exp["config"], dict) else json.loads(exp["config"])
        agent = config["agent"]
        values = []
        for h in HYPERPARAMETERS:
            if h == "episodes":
                values.append(str(config["episodes"]))
            elif h == "seeds":
                values.append(f"{exp['seeds']} (base {config['seeds']['base']})")
            elif h == "buffer_size" and agent.get(h) is None:
                values.append(f"{config['episodes']} (one per episode)")
            elif h == "gradient_steps" and agent.get(h) == -1:
                values.append("-1 (one per episode)")
            else:
                values.append(_fmt(agent.get(h)))
        table[exp["name"]] = values
    return pd.DataFrame(table)


MODEL_COLUMNS = ["parameter", "symbol", "value", "unit"]


def model_params(model: ModelParams, command: CommandParams) -> pd.DataFrame:
    """The pogo-stick parameter table (paper Table I's model half) of a model preset."""
    rows = [
        ("Mass of leg", "m_l", model.rod_mass, "kg"),
        ("Mass of actuator", "m_a", model.actuator_mass, "kg"),
        ("Total mass", "m_t", model.total_mass, "kg"),
        ("Gravity", "g", model.gravity, "m/s^2"),
        ("Cubic spring coefficient", "beta", model.spring_cubic, "N/m^3"),
        ("Spring compression limit", "x_min", model.compression_limit, "m"),
        ("Nominal spring constant", "alpha_nominal", 5760.0, "N/m"),
        ("Nominal damping ratio, narrow", "zeta_nominal", 0.01, "-"),
        ("Nominal damping ratio, broad", "zeta_nominal", 0.075, "-"),
        ("Actuator stroke, first move", "Delta_1", command.stroke_down, "m"),
        ("Actuator stroke, second move", "Delta_2", command.stroke_up, "m"),
        ("Pause between moves", "delta_t", command.pause, "s"),
        ("Max. actuator velocity", "(xdot_a)_max", model.actuator_max_velocity, "m/s"),
        ("Max. actuator acceleration", "(xddot_a)_max", model.actuator_max_accel, "m/s^2"),
        ("Simulated time", "t_f", model.duration, "s"),
        ("Sample interval", "dt", model.sample_interval, "s"),
    ]
    return pd.DataFrame(rows, columns=MODEL_COLUMNS)


DESIGN_COLUMNS = ["experiment_id", "experiment", "space", "reward", "agent", "seeds", "variable", "unit",
                  "mean", "std", "optimum", "height_mean", "height_std", "optimum_height",
                  "reward_mean", "optimum_reward", "regret", "relative_regret"]


def learned_designs(values: pd.DataFrame, learned: pd.DataFrame, variables: pd.DataFrame,
                    optima: dict) -> pd.DataFrame:
    """Per experiment and design variable: mean and std (ddof=0) over seeds of the learned design,
    beside the stored optimum of the same space, model, command and reward.

    ``values``: v_design_values rows of the last episodes (experiment_id, run_id, variable, value);
    ``learned``: v_learned_designs; ``variables``: experiment_variables; ``optima``:
    experiment id -> core.truth.GroundTruth (absent where no optimum is stored). Regret is the
    optimum's reward value minus the mean reward of the learned designs, in the
    reward's unit (m for height), and relative to the optimum.
    """
    rows = []
    for (exp_id, name, space, reward, agent), g in learned.groupby(
            ["experiment_id", "experiment", "space", "reward_name", "agent"], sort=True):
        best = optima.get(exp_id)
        mine = values[values.experiment_id == exp_id]
        for _, var in variables[variables.experiment_id == exp_id].sort_values("position").iterrows():
            v = mine[mine.variable == var["name"]].value
            regret = (best.value - g.reward.mean()) if best else None
            rows.append([exp_id, name, space, reward, agent, len(g), var["name"], var["unit"],
                         float(v.mean()), float(v.std(ddof=0)),
                         best.design.get(var["name"]) if best else None,
                         float(g.height.mean()), float(g.height.std(ddof=0)),
                         best.height if best else None, float(g.reward.mean()),
                         best.value if best else None, regret,
                         regret / best.value if best and best.value else None])
    return pd.DataFrame(rows, columns=DESIGN_COLUMNS)
