"""The report artefacts (the tables and figures of `pogo report`), each registered once, here.

An :class:`Artifact` is a name, a kind (``table`` or ``figure``), what it applies to (the task
kinds whose experiments it needs, and the data it needs: a predicate over
:class:`~pogo_cli.reports.build.ReportData`), the function that builds it, and a one-sentence
caption (the docs' text, docs/usage/report.md). ``--table``/``--figure`` names, ``--all``, the
help text and the completions of `pogo report` all come from :data:`ARTIFACTS`, in its order
(tables first, as ``--all`` writes them).

Build functions are named (``"module:function"``), not imported, as ``pogo_cli.tasks.TASKS``
names its task classes: reading the registry (``pogo --help``) imports no pandas or matplotlib.
A table's builds a DataFrame; a figure's a list of (file stem, Figure) pairs, one per file
(``variables-vs-episode`` draws one per experiment, ``pareto-regret`` one per problem).
A build raises :class:`MissingData` where the database lacks what it needs; its message names
the artefact and the command that makes the data.
"""

from __future__ import annotations

import importlib
import textwrap
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

from pogo_cli.errors import RuntimeFault, UsageError
from pogo_cli.physics.params import ROD_DESIGN

if TYPE_CHECKING:
    from pogo_cli.reports.build import ReportData

TABLE = "table"
FIGURE = "figure"
_BUILD = "pogo_cli.reports.build"
#: The damping ratio's design key (physics.params.ROD_DESIGN): its learning curve's figure is named after it.
_, _DAMPING = ROD_DESIGN


class MissingData(RuntimeFault):
    """The database lacks what a table or figure needs; the message names the command."""


@dataclass(frozen=True)
class Applies:
    """What an artefact applies to, as a predicate over ReportData: a finished experiment of one of
    ``tasks`` (names of ``pogo_cli.tasks.TASKS``; none needed where empty), and ``needs`` (the data
    it draws, loaded through ReportData: true where present; MissingData counts as absent)."""

    tasks: tuple[str, ...] = ()
    needs: Callable[[ReportData], bool] | None = None

    def __call__(self, data: ReportData) -> bool:
        # pogo_cli.tasks (numpy, via core.task) only when a report is built: `pogo --help` reads
        # this registry for its listings and must import no numpy.
        from pogo_cli.tasks import TASKS

        try:
            if self.tasks and all(data.experiments_of(TASKS[name]).empty for name in self.tasks):
                return False
            return self.needs is None or bool(self.needs(data))
        except MissingData:
            return False


@dataclass(frozen=True)
class Artifact:
    """One table or figure of `pogo report`.

    ``build``: ``"module:function"`` of its build function (ReportData -> DataFrame for a table,
    a list of (file stem, Figure) for a figure). ``caption``: one sentence saying what it shows.
    """

    name: str
    kind: str  # TABLE or FIGURE
    applies_to: Applies
    build: str
    caption: str

    @property
    def builder(self) -> Callable[[ReportData], Any]:
        module, _, function = self.build.partition(":")
        return getattr(importlib.import_module(module), function)

    def make(self, data: ReportData):
        """Its DataFrame (a table) or (file stem, Figure) pairs (a figure); MissingData naming it
        (rather than the data it lacked) where the database lacks what it needs."""
        try:
            return self.builder(data)
        except MissingData as exc:
            what, sep, why = str(exc).partition(": ")
            if what == self.name or not sep:
                raise
            raise MissingData(f"{self.name}: {why}") from None


# -- what the artefacts need (each loads it through ReportData, once) ---------------------------

def _always(data: ReportData) -> bool:
    return True


def _learned(data: ReportData) -> bool:  # TD3's learned designs (their last episodes)
    return not data.learned.empty


def _paper_learner(data: ReportData) -> bool:  # runs of the learner whose settings Table I prints
    return not data.paper_learner_experiments.empty


def _paper_cases(data: ReportData) -> bool:  # TD3 runs of the paper's four cases
    return not data.curves.empty


def _paper_jumps(data: ReportData) -> bool:
    return _learned(data) and not data.representative.empty


def _sweep(space: str) -> Callable[[ReportData], bool]:
    return lambda data: data.sweep(space) is not None


#: The optima codesign-jump draws: the co-designed command's and the paper's.
_CODESIGN_JUMP = (["space=codesign"], ["space=narrow"])


def _codesign_optima(data: ReportData) -> bool:
    return all(data.optimum_for(overrides, "codesign-jump") for overrides in _CODESIGN_JUMP)


def _learner_cases(data: ReportData) -> bool:  # single-objective experiments with a stored optimum
    return bool(data.learner_cases)


def _pareto_cases(data: ReportData) -> bool:  # multi-objective experiments with a reference front
    return bool(data.pareto_cases)


def _backend_twins(data: ReportData) -> bool:  # TD3 experiments with an agent.backend=sb3 twin
    return not data.backend_twins.empty


def _controller_cases(data: ReportData) -> bool:  # controller experiments with a trajectory optimum
    return bool(data.controller_cases("controllers"))


def _codesign_cases(data: ReportData) -> bool:  # co-design experiments with a joint optimum
    return bool(data.codesign_cases("codesign"))


def _budget_cases(data: ReportData) -> bool:  # controller or co-design experiments with a ground truth
    return bool(data.budget_problems("budget"))


def _budget_curves(data: ReportData) -> bool:  # ... of a learner or method run at two budgets or more
    return bool(data.budget_curves("regret-vs-budget"))


_DESIGN, _CONTROL, _CODESIGN = ("design",), ("control",), ("codesign",)
_LEARNED_CONTROL = ("control", "codesign")


def _table(name: str, tasks: tuple[str, ...], needs, build: str, caption: str) -> Artifact:
    return Artifact(name, TABLE, Applies(tasks, needs), f"{_BUILD}:{build}", caption)


def _figure(name: str, tasks: tuple[str, ...], needs, build: str, caption: str) -> Artifact:
    return Artifact(name, FIGURE, Applies(tasks, needs), f"{_BUILD}:{build}", caption)


#: Every table and figure of `pogo report`, in the order `--all` writes them.
ARTIFACTS: tuple[Artifact, ...] = (
    _table("learned-params", _DESIGN, _learned, "_table_learned_params",
           "The paper's Table II: per experiment, mean and std over seeds of the learned spring constant, damping "
           "ratio and height, with the paper's published values in the adjacent paper_* columns and the original "
           "runs' heights in original_height_*."),
    _table("hyperparameters", _DESIGN, _paper_learner, "_table_hyperparameters",
           "Table I as each stored experiment actually used it, from its stored config, beside the paper's printed "
           "values."),
    _table("model-params", (), _always, "_table_model_params",
           "The pogo-stick parameters of the model preset chosen by the overrides, e.g. model=paper_table."),
    _table("learned-designs", _DESIGN, _learned, "_table_learned_designs",
           "Every design variable of every experiment, mean and std over seeds, beside the stored optimum of the "
           "same space, model, command and reward, with the regret."),
    _table("learners", _DESIGN, _learner_cases, "_table_learners",
           "One row per experiment with a stored optimum: inference and simple regret, targets reached, aRT, "
           "seconds per seed."),
    _table("pareto", _DESIGN, _pareto_cases, "_table_pareto",
           "Per multi-objective experiment, its reference point and front's hypervolume, and over seeds the median "
           "hypervolume, relative hypervolume regret (median, 25 and 75 %), IGD+, front size and seconds per seed."),
    _table("backends", _DESIGN, _backend_twins, "_table_backends",
           "Each TD3 experiment against its agent.backend=sb3 twin (the same config): learned spring constant "
           "means, Kolmogorov-Smirnov test, heights."),
    _table("controllers", _CONTROL, _controller_cases, "_table_controllers",
           "Each controller's final rollout against the trajectory optimum of its task: max height, regret, and "
           "seconds per seed."),
    _table("codesign", _CODESIGN, _codesign_cases, "_table_codesign",
           "Each concurrent-design method's final design and height against the joint optimum, env steps to reach "
           "1/0.1 % of it, with the stutter command's and the co-designed command's optima below."),
    _table("budget", _LEARNED_CONTROL, _budget_cases, "_table_budget",
           "Regret against budget: per controller task and co-design problem, each learner's or method's "
           "experiments by budget, with the relative regret's median and IQR, the seeds within 5 and 1 % of the "
           "ground truth, the env steps to reach 5 and 1 %, and the wall time."),
    _figure("jump-command", (), _always, "_draw_jump_command",
            "The paper's Fig. 2: the stutter jump command, the actuator's acceleration against time."),
    _figure("actuator-motion", (), _always, "_draw_actuator_motion",
            "The paper's Fig. 3: the resulting actuator position and velocity against time."),
    _figure("impulse-decomposition", (), _always, "_draw_impulse_decomposition",
            "The paper's Fig. 4: the impulse sequence, each impulse's step, and their sum (the command)."),
    _figure("stutter-jump", (), _always, "_draw_stutter_jump",
            "The paper's Fig. 5: rod height and actuator position of an example stutter jump against time."),
    _figure("design-space-narrow", (), _sweep("narrow"), "_draw_design_space_narrow",
            "Sweep heights over the narrow space's spring constant and damping ratio, learned designs overlaid."),
    _figure("design-space-broad", (), _sweep("broad"), "_draw_design_space_broad",
            "Sweep heights over the broad space's spring constant and damping ratio, learned designs overlaid."),
    _figure("height-vs-episode", _DESIGN, _paper_cases, "_draw_height_vs_episode",
            "Height against the episode, mean +- std over seeds, both rewards, one file per design space."),
    _figure("reward-vs-episode", _DESIGN, _paper_cases, "_draw_reward_vs_episode",
            "Reward against the episode, mean +- std over seeds, both rewards, one file per design space."),
    _figure("spring-vs-episode", _DESIGN, _paper_cases, "_draw_spring_vs_episode",
            "Spring constant against the episode, mean +- std over seeds, both rewards, one file per design space."),
    _figure(f"{_DAMPING}-vs-episode", _DESIGN, _paper_cases, "_draw_damping_vs_episode",
            "Damping ratio against the episode, mean +- std over seeds, both rewards, one file per design space."),
    _figure("height-vs-time", _DESIGN, _paper_jumps, "_draw_height_vs_time",
            "The jump of the mean learned design of each of the paper's cases, height against time."),
    _figure("variables-vs-episode", _DESIGN, None, "_draw_variable_curves",
            "One file per experiment: each design variable's mean +- std over seeds against the episode."),
    _figure("codesign-jump", (), _codesign_optima, "_draw_codesign_jump",
            "The stored co-design optimum's jump and command against the paper's."),
    _figure("learner-regret", _DESIGN, _learner_cases, "_draw_learner_regret",
            "One file per space and reward: each learner's median relative simple regret with its 25-75 % band "
            "against evaluations, log-log."),
    _figure("learner-ecdf", _DESIGN, _learner_cases, "_draw_learner_ecdf",
            "One file per space and reward: each learner's COCO runtime ECDF of the 1, 0.1 and 0.01 % targets."),
    _figure("pareto", _DESIGN, _pareto_cases, "_draw_pareto",
            "One file per multi-objective experiment: the reference front, each seed's non-dominated set and the "
            "front of all seeds."),
    _figure("pareto-regret", _DESIGN, _pareto_cases, "_draw_pareto_regret",
            "One file per multi-objective problem: each learner's median relative hypervolume regret with its "
            "25-75 % band against evaluations."),
    _figure("control-learning-curves", _CONTROL, _controller_cases, "_draw_control_learning_curves",
            "One file per control task: each controller's max height against env steps, median and 25-75 % band "
            "over seeds, with the trajectory optimum and the stutter command."),
    _figure("control-trajectories", _CONTROL, _controller_cases, "_draw_control_trajectories",
            "One file per control task: learned, optimal and stutter trajectories."),
    _figure("codesign-designs", _CODESIGN, _codesign_cases, "_draw_codesign_designs",
            "One file per co-design space and control task: each seed's design against env steps."),
    _figure("codesign-heights", _CODESIGN, _codesign_cases, "_draw_codesign_heights",
            "One file per co-design space and control task: height against env steps, median and IQR."),
    _figure("codesign-trajectory", _CODESIGN, _codesign_cases, "_draw_codesign_trajectory",
            "One file per co-design space and control task: the best co-designed jump beside the stutter."),
    _figure("regret-vs-budget", _LEARNED_CONTROL, _budget_curves, "_draw_regret_vs_budget",
            "One file per controller task and co-design problem: each learner's or method's median relative "
            "regret with its 25-75 % band against the budget, log-log, with the stutter (and the co-designed "
            "command) as lines."),
)

BY_NAME: dict[tuple[str, str], Artifact] = {(a.kind, a.name): a for a in ARTIFACTS}
#: The names of the tables and of the figures, in registry order.
TABLES: tuple[str, ...] = tuple(a.name for a in ARTIFACTS if a.kind == TABLE)
FIGURES: tuple[str, ...] = tuple(a.name for a in ARTIFACTS if a.kind == FIGURE)


def of_kind(kind: str) -> tuple[Artifact, ...]:
    """The tables (``TABLE``) or the figures (``FIGURE``), in registry order."""
    return tuple(a for a in ARTIFACTS if a.kind == kind)


def names(kind: str) -> tuple[str, ...]:
    return TABLES if kind == TABLE else FIGURES


def unknown(kind: str, name: str) -> UsageError:
    """The error of an unknown ``--table``/``--figure`` name, listing the registered ones."""
    return UsageError(f"--{kind} {name}: unknown {kind} (valid: {', '.join(names(kind))})")


def artifact(kind: str, name: str) -> Artifact:
    """The registered table or figure of this name; UsageError listing the valid names if none."""
    try:
        return BY_NAME[(kind, name)]
    except KeyError:
        raise unknown(kind, name) from None


def figure_families(name: str) -> list[str]:
    """The figures that may draw a file named ``name``: ``name`` itself, or each figure ``name``
    starts with followed by ``-`` (``pareto-NAME`` is one file of ``pareto``), longest first
    (``pareto-regret-narrow-height`` is tried as ``pareto-regret`` before ``pareto``); empty for
    an unknown name."""
    if name in FIGURES:
        return [name]
    return sorted((f for f in FIGURES if name.startswith(f"{f}-")), key=len, reverse=True)


def complete(kind: str, incomplete: str) -> list[str]:
    """Shell completion of a ``--table``/``--figure`` name."""
    return [name for name in names(kind) if name.startswith(incomplete)]


def listing(kind: str) -> str:
    """The names, ``a, b or c``."""
    *rest, last = names(kind)
    return f"{', '.join(rest)} or {last}"


def help_text(kind: str, width: int = 76) -> str:
    """One block per artefact, ``name  caption`` wrapped to ``width``, as click prints it unwrapped
    (``\\b``)."""
    indent = max(len(name) for name in names(kind)) + 4
    lines = ["\b"]
    for a in of_kind(kind):
        lines += textwrap.wrap(a.caption, width, initial_indent=f"  {a.name}".ljust(indent),
                               subsequent_indent=" " * indent)
    return "\n".join(lines)
