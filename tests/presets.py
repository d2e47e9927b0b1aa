"""The physics presets of conf/ (the YAML is the one source of defaults)."""

from dataclasses import replace

from pogo_cli.config.loader import physics_preset

MODEL, COMMAND = physics_preset()
PAPER_TABLE, _ = physics_preset(["model=paper_table"])


def model(**changes):
    """The reference model with some parameters changed."""
    return replace(MODEL, **changes)


def command(**changes):
    """The stutter command with some parameters changed."""
    return replace(COMMAND, **changes)


#: The TD3 backend of every experiment stored before 0.6 (they all ran SB3's update): the
#: override that resumes one now that the default backend is the fused one.
STORED_TD3 = "agent.backend=sb3"
