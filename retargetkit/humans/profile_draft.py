"""``retargetkit profile init``: a profile YAML drafted for a rig from its matched roles, units and axes."""

from __future__ import annotations

from retargetkit.humans.rig_pose import detect_axes_and_units, sample_positions
from retargetkit.humans.rig_roles import REQUIRED, match_rig


def draft_profile_yaml(motion, name: str, source: str = "") -> tuple[str, str]:
    """A profile YAML for ``motion``'s rig (``retargetkit profile init``), and a one-line summary.

    Roles the matcher placed by tree position only are marked "check"; roles
    it could not find are left as commented ``TODO`` lines to fill in.
    """
    import yaml

    from retargetkit.kinematics.skeleton import BODY_ROLES

    sk = motion.skeleton
    m = match_rig(sk)
    a = detect_axes_and_units(sk, m.roles, sample_positions(motion))

    def flow(items) -> str:
        return yaml.safe_dump(list(items), default_flow_style=True, width=100000).strip()

    lines = [f"# Drafted by 'retargetkit profile init {source}' from a rig of family '{m.family}'"
             f" (matched by names and tree, confidence {m.confidence:.2f}).",
             "# Check the roles marked 'check', fill in the TODO lines, then use it with 'profile: THIS.yaml'.",
             f"name: {yaml.safe_dump(name, default_style=None).strip().splitlines()[0]}",
             f"description: drafted from {yaml.safe_dump(source or name).strip().splitlines()[0]}",
             f"units: {a.units}  # detected: the rest pose is {a.height_units:.4g} units tall = {a.height_m:.2f} m",
             f"up: {a.up}  # detected from the animation", f"forward: {a.forward}  # detected from the shoulders or hips",
             f"joints: {flow(sk.names)}", f"spine_chain: {flow(m.spine_chain)}", "roles:"]
    for role in BODY_ROLES:
        if role in m.roles:
            mark = "  # check: placed by its position in the tree" if role in m.by_tree else ""
            lines.append(f"  {role}: {yaml.safe_dump(m.roles[role]).strip().splitlines()[0]}{mark}")
        elif role in REQUIRED:
            lines.append(f"  # {role}: TODO (not found; needed for retargeting)")
    lines.append("end_effectors:")
    for role, joint in m.end_effectors.items():
        lines.append(f"  {role}: {yaml.safe_dump(joint).strip().splitlines()[0]}")
    if not m.end_effectors:
        lines[-1] = "end_effectors: {}"
    for note in m.notes + a.notes:
        lines.append(f"# note: {note}")
    summary = (f"{len(m.roles)} roles matched ({len(m.by_tree)} by tree position"
               + (f": {', '.join(m.by_tree)}" if m.by_tree else "") + "), missing: "
               + (", ".join(m.missing) if m.missing else "none")
               + f"; units {a.units}, up {a.up}, forward {a.forward}, height {a.height_m:.2f} m")
    return "\n".join(lines) + "\n", summary


__all__ = ["draft_profile_yaml"]
