"""Concurrent design: the mechanism and its controller learned together (``codesign=...``).

``problem``: the co-design problem (a space over model keys, the control task on
each design); ``budget``: the equal budget of simulated env steps; ``methods``:
alternating, distribution, nested, as-action; ``truth``: the joint optimum over
the design and the open-loop trajectory. No SQL here; torch only inside a seed.
"""

METHOD_NAMES = ("alternating", "distribution", "nested", "as-action")

