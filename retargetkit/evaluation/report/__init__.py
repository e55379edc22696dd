"""``retargetkit report RUN_DIR``: an HTML and a markdown report of a run's outputs.

RUN_DIR is what the ``files`` sink writes: one folder per retargeter with
``joints.csv`` and ``metrics.json`` (and ``targets.csv`` / ``ee.csv`` for the
trajectory plots, ``contact_sheet.png`` / ``render.mp4`` from the MuJoCo
sink). The report holds a comparison table (one row per retargeter), one
detailed table per retargeter, and plots: human (scaled target) against
robot end-effector paths per role, end-effector error over time, and joint
angles against their limits; the MuJoCo contact sheets are embedded.
``index.html`` is self-contained (images inline); ``report.md`` links the
PNG files next to it.

One module per job: ``run`` reads the run folder (through :mod:`retargetkit.formats.runfolder`),
``tables`` makes the metric tables, ``plots`` the figures (matplotlib, imported when drawing),
``document`` writes the HTML and markdown; the CLI sub-command is :mod:`retargetkit.cli.report`.
"""

from retargetkit.evaluation.report.document import write_report
from retargetkit.evaluation.report.plots import plot_ee, plot_error, plot_joints
from retargetkit.evaluation.report.run import EE_ROLES, Positions, RunEntry, find_robot, load_run
from retargetkit.evaluation.report.tables import detail_rows, summary_rows

__all__ = ["EE_ROLES", "Positions", "RunEntry", "detail_rows", "find_robot", "load_run", "plot_ee", "plot_error",
           "plot_joints", "summary_rows", "write_report"]
